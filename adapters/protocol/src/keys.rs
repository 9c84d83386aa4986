//! Key expressions: `tfsi/<run>/<participant>/{register,advance,commit,finish,heartbeat}`.

use crate::error::ProtocolError;

/// The name the coordinator uses for its own heartbeat; no participant may take it.
pub const COORDINATOR: &str = "coordinator";

/// Check that `name` can be one chunk of a key expression (no `/`, no
/// wildcards or zenoh's reserved characters, not empty).
pub fn validate_name(what: &'static str, name: &str) -> Result<(), ProtocolError> {
    let reason = if name.is_empty() {
        Some("it is empty")
    } else if name
        .chars()
        .any(|c| matches!(c, '/' | '*' | '$' | '?' | '#' | '@') || c.is_whitespace())
    {
        Some("use letters, digits, '-', '_' and '.' only (no '/', '*', '$', '?', '#', '@' or spaces)")
    } else if !name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
    {
        Some("use letters, digits, '-', '_' and '.' only")
    } else {
        None
    };
    match reason {
        Some(reason) => Err(ProtocolError::InvalidName {
            what,
            name: name.to_string(),
            reason,
        }),
        None => Ok(()),
    }
}

pub(crate) fn validate_participant(name: &str) -> Result<(), ProtocolError> {
    validate_name("participant", name)?;
    if name == COORDINATOR {
        return Err(ProtocolError::InvalidName {
            what: "participant",
            name: name.to_string(),
            reason: "`coordinator` is reserved for the coordinator's heartbeat",
        });
    }
    Ok(())
}

/// The keys of one participant in one run.
#[derive(Debug, Clone)]
pub struct Keys {
    pub register: String,
    pub advance: String,
    pub commit: String,
    pub finish: String,
    pub heartbeat: String,
}

impl Keys {
    pub fn new(run: &str, participant: &str) -> Self {
        let base = format!("tfsi/{run}/{participant}");
        Keys {
            register: format!("{base}/register"),
            advance: format!("{base}/advance"),
            commit: format!("{base}/commit"),
            finish: format!("{base}/finish"),
            heartbeat: format!("{base}/heartbeat"),
        }
    }
}

/// `tfsi/<run>/*/<leaf>`: what the coordinator listens on for all participants.
pub fn all_participants(run: &str, leaf: &str) -> String {
    format!("tfsi/{run}/*/{leaf}")
}

/// The participant chunk of `tfsi/<run>/<participant>/<leaf>`.
pub fn participant_of(key: &str) -> Option<&str> {
    let mut parts = key.split('/');
    match (
        parts.next(),
        parts.next(),
        parts.next(),
        parts.next(),
        parts.next(),
    ) {
        (Some("tfsi"), Some(_), Some(p), Some(_), None) => Some(p),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_that_would_break_key_expressions_are_rejected() {
        for bad in ["", "a/b", "a*", "$x", "a b", "ü"] {
            assert!(validate_name("run", bad).is_err(), "{bad:?} accepted");
        }
        for good in ["solid", "fluid-1", "run_2026.01"] {
            validate_name("run", good).unwrap();
        }
        assert!(validate_participant("coordinator").is_err());
    }

    #[test]
    fn participant_is_read_back_from_its_keys() {
        let k = Keys::new("r1", "solid");
        for key in [&k.register, &k.advance, &k.commit, &k.finish, &k.heartbeat] {
            assert_eq!(participant_of(key), Some("solid"));
        }
        assert_eq!(participant_of("tfsi/r1/solid"), None);
        assert_eq!(participant_of("other/r1/solid/advance"), None);
    }
}
