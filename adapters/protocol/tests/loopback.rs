//! By default nothing listens where another host could reach it.

mod common;

use std::time::Duration;

use common::*;
use tfsi_protocol::network::{is_loopback, listen_endpoints, zenoh_config};
use tfsi_protocol::NetworkConfig;

#[test]
fn default_config_listens_on_loopback_only() {
    let net = NetworkConfig::default();
    assert!(!net.listen.is_empty());
    assert!(net.connect.is_empty(), "{:?}", net.connect);
    for e in &net.listen {
        assert!(
            is_loopback(e),
            "default listen endpoint {e} is reachable from outside"
        );
    }
    // What zenoh itself will be told, for both sides.
    let coordinator = zenoh_config(&net.listen, &net.connect, Duration::from_secs(1)).unwrap();
    let listen = listen_endpoints(&coordinator).unwrap();
    assert_eq!(listen, net.listen);
    let participant = zenoh_config(
        &[],
        &["tcp/127.0.0.1:7447".to_string()],
        Duration::from_secs(1),
    )
    .unwrap();
    assert_eq!(
        listen_endpoints(&participant).unwrap(),
        Vec::<String>::new()
    );
    // Scouting would open UDP sockets on all interfaces.
    for key in ["scouting/multicast/enabled", "scouting/gossip/enabled"] {
        assert_eq!(coordinator.get_json(key).unwrap(), "false", "{key}");
    }
}

#[test]
fn network_section_rejects_unknown_keys() {
    let err = toml::from_str::<NetworkConfig>("listen = [\"tcp/127.0.0.1:0\"]\nlisten_on = []\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("listen_on"), "{err}");
}

/// Sockets this process has in LISTEN state, as (address, port) from
/// /proc/net/tcp{,6}, matched to our file descriptors by inode.
#[cfg(target_os = "linux")]
fn listening_sockets() -> Vec<(String, u16)> {
    use std::collections::HashSet;
    let inodes: HashSet<String> = std::fs::read_dir("/proc/self/fd")
        .unwrap()
        .filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
        .filter_map(|l| {
            let s = l.to_string_lossy().to_string();
            s.strip_prefix("socket:[")?
                .strip_suffix(']')
                .map(str::to_string)
        })
        .collect();
    let mut out = Vec::new();
    for table in ["/proc/net/tcp", "/proc/net/tcp6"] {
        let Ok(text) = std::fs::read_to_string(table) else {
            continue;
        };
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() < 10 || f[3] != "0A" || !inodes.contains(f[9]) {
                continue;
            }
            let (addr, port) = f[1].split_once(':').unwrap();
            out.push((addr.to_string(), u16::from_str_radix(port, 16).unwrap()));
        }
    }
    out
}

#[cfg(target_os = "linux")]
fn is_loopback_hex(addr: &str) -> bool {
    match addr.len() {
        // IPv4 in host (little-endian) byte order: 127.x.x.x ends in "7F".
        8 => addr.ends_with("7F"),
        // ::1, or ::ffff:127.x.x.x
        32 => {
            addr == "00000000000000000000000001000000"
                || (addr.starts_with("0000000000000000FFFF0000") && addr.ends_with("7F"))
        }
        _ => false,
    }
}

#[cfg(target_os = "linux")]
#[test]
fn open_sessions_bind_no_socket_beyond_loopback() {
    let before = listening_sockets();
    let run = run_id("sockets");
    let c = coordinator(&run);
    let _participant = raw_session(&c);
    std::thread::sleep(Duration::from_millis(300));
    let ours: Vec<_> = listening_sockets()
        .into_iter()
        .filter(|s| !before.contains(s))
        .collect();
    let port: u16 = c.endpoints()[0]
        .rsplit(':')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        ours.iter().any(|(_, p)| *p == port),
        "the coordinator's port {port} is not listening: {ours:?}"
    );
    for (addr, port) in &ours {
        assert!(
            is_loopback_hex(addr),
            "listening on {addr}:{port} (not loopback)"
        );
    }
    // One listener: the participant side opens none.
    assert_eq!(ours.len(), 1, "{ours:?}");
}
