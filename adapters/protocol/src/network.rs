//! Zenoh session setup. By default the coordinator listens on loopback only
//! and participants connect to it; no scouting (multicast or gossip), no
//! router. Other hosts are reached only through endpoints given explicitly.

use std::net::{SocketAddr, TcpListener, ToSocketAddrs};
use std::str::FromStr;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use zenoh::Wait;

use crate::error::ProtocolError;

/// Environment variable that carries the coordinator's endpoints to the
/// participants it launches (comma-separated zenoh endpoints).
pub const ENV_CONNECT: &str = "TFSI_ZENOH_CONNECT";
/// Environment variable with the run id.
pub const ENV_RUN: &str = "TFSI_RUN";
/// Environment variable with the participant's name.
pub const ENV_PARTICIPANT: &str = "TFSI_PARTICIPANT";

/// The coordinator's `[network]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    /// Endpoints the coordinator listens on; port 0 picks a free port.
    pub listen: Vec<String>,
    /// Endpoints the coordinator connects to itself (another host's router
    /// or peer); empty by default.
    pub connect: Vec<String>,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        NetworkConfig {
            listen: vec!["tcp/127.0.0.1:0".to_string()],
            connect: Vec::new(),
        }
    }
}

fn check_endpoint(endpoint: &str) -> Result<(), ProtocolError> {
    if endpoint.contains('"') || endpoint.contains('\\') {
        return Err(ProtocolError::InvalidEndpoint {
            endpoint: endpoint.to_string(),
            reason: "quotes and backslashes are not allowed".to_string(),
        });
    }
    zenoh::config::EndPoint::from_str(endpoint)
        .map(|_| ())
        .map_err(|e| ProtocolError::InvalidEndpoint {
            endpoint: endpoint.to_string(),
            reason: e.to_string(),
        })
}

/// The `host:port` of a `tcp/host:port[#config]` endpoint.
fn tcp_address(endpoint: &str) -> Option<&str> {
    let rest = endpoint.strip_prefix("tcp/")?;
    Some(rest.split(['#', '?']).next().unwrap_or(rest))
}

/// Replace port 0 in a tcp endpoint by a free port on the same address, so
/// the endpoint can be handed to children before they start. (Zenoh only
/// reports non-loopback locators, so we cannot ask it afterwards.) The port
/// is free when we pick it; a race with another process is reported by the
/// listen failing, which [`crate::Coordinator::open`] retries.
pub(crate) fn resolve_port_zero(endpoint: &str) -> Result<String, ProtocolError> {
    let Some(address) = tcp_address(endpoint) else {
        return Ok(endpoint.to_string());
    };
    let bad = |reason: String| ProtocolError::InvalidEndpoint {
        endpoint: endpoint.to_string(),
        reason,
    };
    let addr: SocketAddr = address
        .to_socket_addrs()
        .map_err(|e| bad(e.to_string()))?
        .next()
        .ok_or_else(|| bad("the address resolves to nothing".to_string()))?;
    if addr.port() != 0 {
        return Ok(endpoint.to_string());
    }
    let listener = TcpListener::bind(addr).map_err(|e| bad(format!("cannot bind: {e}")))?;
    let port = listener
        .local_addr()
        .map_err(|e| bad(format!("cannot read the bound port: {e}")))?
        .port();
    let host = &address[..address.rfind(':').unwrap_or(address.len())];
    let tail = &endpoint["tcp/".len() + address.len()..];
    Ok(format!("tcp/{host}:{port}{tail}"))
}

/// Whether an endpoint can only be reached from this machine.
pub fn is_loopback(endpoint: &str) -> bool {
    let Some(address) = tcp_address(endpoint).or_else(|| {
        endpoint
            .strip_prefix("udp/")
            .or_else(|| endpoint.strip_prefix("tls/"))
            .or_else(|| endpoint.strip_prefix("quic/"))
    }) else {
        // unixsock-stream and similar are local by nature.
        return endpoint.starts_with("unixsock-stream/");
    };
    let address = address.split(['#', '?']).next().unwrap_or(address);
    match address.to_socket_addrs() {
        Ok(mut addrs) => addrs.all(|a| a.ip().is_loopback()),
        Err(_) => false,
    }
}

fn json_list(items: &[String]) -> String {
    // Endpoints are checked to hold no quotes or backslashes, so Debug
    // quoting is valid JSON.
    format!("{items:?}")
}

fn insert(config: &mut zenoh::Config, key: &str, value: &str) -> Result<(), ProtocolError> {
    config
        .insert_json5(key, value)
        .map_err(|e| ProtocolError::session(format!("config {key} = {value}"), e))
}

/// A peer-mode config with scouting off and exactly these endpoints (an
/// empty `listen` opens no listening socket at all).
pub fn zenoh_config(
    listen: &[String],
    connect: &[String],
    connect_timeout: Duration,
) -> Result<zenoh::Config, ProtocolError> {
    for e in listen.iter().chain(connect) {
        check_endpoint(e)?;
    }
    let mut c = zenoh::Config::default();
    insert(&mut c, "mode", "\"peer\"")?;
    insert(&mut c, "scouting/multicast/enabled", "false")?;
    insert(&mut c, "scouting/gossip/enabled", "false")?;
    insert(&mut c, "listen/endpoints", &json_list(listen))?;
    insert(&mut c, "listen/exit_on_failure", "true")?;
    insert(&mut c, "connect/endpoints", &json_list(connect))?;
    insert(
        &mut c,
        "connect/timeout_ms",
        &connect_timeout.as_millis().to_string(),
    )?;
    insert(&mut c, "connect/exit_on_failure", "true")?;
    // Fields are megabytes: a larger receive buffer keeps more of a
    // fragmented message in flight (zenoh's advice for large messages).
    insert(&mut c, "transport/link/rx/buffer_size", "16777216")?;
    Ok(c)
}

/// Read the endpoints a zenoh config will listen on (for checks and tests).
pub fn listen_endpoints(config: &zenoh::Config) -> Result<Vec<String>, ProtocolError> {
    let json = config
        .get_json("listen/endpoints")
        .map_err(|e| ProtocolError::session("reading listen/endpoints", e))?;
    // The value is a JSON list of strings, or a per-mode object; collect every
    // quoted string so that no listener hides in a mode we did not expect.
    Ok(json
        .split('"')
        .enumerate()
        .filter(|(i, s)| i % 2 == 1 && s.contains('/'))
        .map(|(_, s)| s.to_string())
        .collect())
}

pub fn open(config: zenoh::Config, context: &str) -> Result<zenoh::Session, ProtocolError> {
    zenoh::open(config)
        .wait()
        .map_err(|e| ProtocolError::session(context.to_string(), e))
}

/// Split a comma-separated endpoint list (the [`ENV_CONNECT`] format).
pub fn parse_endpoint_list(list: &str) -> Vec<String> {
    list.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(str::to_string)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn port_zero_becomes_a_free_port_on_the_same_host() {
        let e = resolve_port_zero("tcp/127.0.0.1:0").unwrap();
        let port: u16 = e.rsplit(':').next().unwrap().parse().unwrap();
        assert!(port > 0);
        assert!(e.starts_with("tcp/127.0.0.1:"));
        assert_eq!(
            resolve_port_zero("tcp/127.0.0.1:7447").unwrap(),
            "tcp/127.0.0.1:7447"
        );
        let e = resolve_port_zero("tcp/[::1]:0").unwrap();
        assert!(e.starts_with("tcp/[::1]:") && !e.ends_with(":0"), "{e}");
    }

    #[test]
    fn loopback_is_told_from_reachable_addresses() {
        assert!(is_loopback("tcp/127.0.0.1:7447"));
        assert!(is_loopback("tcp/[::1]:7447"));
        assert!(is_loopback("tcp/localhost:7447"));
        assert!(!is_loopback("tcp/0.0.0.0:7447"));
        assert!(!is_loopback("tcp/[::]:0"));
        assert!(!is_loopback("tcp/192.0.2.1:7447"));
    }

    #[test]
    fn bad_endpoints_are_refused_with_their_text() {
        let err = zenoh_config(&["nonsense".to_string()], &[], Duration::from_secs(1)).unwrap_err();
        assert!(err.to_string().contains("nonsense"), "{err}");
        let err =
            zenoh_config(&["tcp/\"x\":1".to_string()], &[], Duration::from_secs(1)).unwrap_err();
        assert!(err.to_string().contains("quotes"), "{err}");
    }

    #[test]
    fn endpoint_lists_split_on_commas() {
        assert_eq!(
            parse_endpoint_list(" tcp/127.0.0.1:1, tcp/[::1]:2 ,"),
            vec!["tcp/127.0.0.1:1", "tcp/[::1]:2"]
        );
    }
}
