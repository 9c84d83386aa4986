//! Starting and supervising participant processes: each one gets the run's
//! zenoh endpoint in its environment and its output in `logs/<name>.log`.
//!
//! Participants also run with glibc's malloc putting its large blocks on
//! transparent huge pages ([`HUGE_PAGES_TUNABLE`]): the built-in fluid's
//! LU factors are gigabytes at production resolution, and with 4 KiB pages
//! the kernel spends about half a second of every run's exit tearing down
//! their page tables (docs/performance.md, session 8).

use std::ffi::OsString;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use tfsi_protocol::{ENV_CONNECT, ENV_PARTICIPANT, ENV_RUN};

/// Start participant `name` the way `coordinator up` does: `program
/// participant <config> --output <output>`, with the run's zenoh endpoint,
/// run id and its name in the environment, stdout and stderr to `log`.
pub fn spawn_participant(
    name: &str,
    program: &Path,
    config: &Path,
    output: &Path,
    connect: &str,
    run: &str,
    log: &Path,
) -> Result<ChildProcess, LaunchError> {
    let args: Vec<OsString> = vec![
        "participant".into(),
        config.as_os_str().to_owned(),
        "--output".into(),
        output.as_os_str().to_owned(),
    ];
    ChildProcess::spawn(
        name,
        program,
        &args,
        &participant_env(connect, run, name),
        log,
    )
}

/// The environment a participant needs: where to connect, the run id and
/// its own name (what a participant started by hand must be given).
pub fn participant_env(connect: &str, run: &str, participant: &str) -> Vec<(String, String)> {
    vec![
        (ENV_CONNECT.to_string(), connect.to_string()),
        (ENV_RUN.to_string(), run.to_string()),
        (ENV_PARTICIPANT.to_string(), participant.to_string()),
    ]
}

#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    #[error("cannot find the `{program}` executable next to the coordinator ({dir}) or on PATH; build the workspace first (`cargo build --release`)")]
    NotFound { program: String, dir: String },
    #[error("cannot start participant `{participant}` ({program}): {reason}")]
    Spawn {
        participant: String,
        program: String,
        reason: String,
    },
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
}

/// A running participant process.
pub struct ChildProcess {
    pub name: String,
    pub log: PathBuf,
    child: std::process::Child,
}

/// Find `program` next to the running executable (cargo puts all binaries of
/// a workspace in one directory), then on PATH.
pub fn find_executable(program: &str) -> Result<PathBuf, LaunchError> {
    let here = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf));
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(dir) = &here {
        candidates.push(dir.join(program));
        // Test binaries live in target/<profile>/deps.
        if dir.ends_with("deps") {
            if let Some(parent) = dir.parent() {
                candidates.push(parent.join(program));
            }
        }
    }
    if let Some(path) = std::env::var_os("PATH") {
        candidates.extend(std::env::split_paths(&path).map(|d| d.join(program)));
    }
    candidates
        .into_iter()
        .find(|p| p.is_file())
        .ok_or_else(|| LaunchError::NotFound {
            program: program.to_string(),
            dir: here.map(|d| d.display().to_string()).unwrap_or_default(),
        })
}

/// The glibc tunable (glibc 2.35 and later; other C libraries ignore it)
/// that makes malloc madvise its mmap'd blocks `MADV_HUGEPAGE`, which the
/// kernel honours when `/sys/kernel/mm/transparent_hugepage/enabled` is
/// `madvise` (Debian's default) or `always`.
pub const HUGE_PAGES_TUNABLE: &str = "glibc.malloc.hugetlb=1";

/// `GLIBC_TUNABLES` for a participant: the caller's, with
/// [`HUGE_PAGES_TUNABLE`] appended unless it already sets that tunable.
pub fn participant_tunables(existing: Option<&str>) -> String {
    match existing {
        None | Some("") => HUGE_PAGES_TUNABLE.to_string(),
        Some(t)
            if t.split(':')
                .any(|kv| kv.starts_with("glibc.malloc.hugetlb=")) =>
        {
            t.to_string()
        }
        Some(t) => format!("{t}:{HUGE_PAGES_TUNABLE}"),
    }
}

impl ChildProcess {
    /// Start `program args` with `env` added, stdout and stderr to `log`.
    pub fn spawn(
        name: &str,
        program: &Path,
        args: &[OsString],
        env: &[(String, String)],
        log: &Path,
    ) -> Result<Self, LaunchError> {
        let file = File::create(log).map_err(|e| LaunchError::Io {
            path: log.display().to_string(),
            reason: e.to_string(),
        })?;
        let err_file = file.try_clone().map_err(|e| LaunchError::Io {
            path: log.display().to_string(),
            reason: e.to_string(),
        })?;
        let mut cmd = Command::new(program);
        cmd.args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::from(file))
            .stderr(Stdio::from(err_file));
        let tunables = std::env::var("GLIBC_TUNABLES").ok();
        cmd.env("GLIBC_TUNABLES", participant_tunables(tunables.as_deref()));
        for (k, v) in env {
            cmd.env(k, v);
        }
        let child = cmd.spawn().map_err(|e| LaunchError::Spawn {
            participant: name.to_string(),
            program: program.display().to_string(),
            reason: e.to_string(),
        })?;
        Ok(ChildProcess {
            name: name.to_string(),
            log: log.to_path_buf(),
            child,
        })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The exit status if the process has ended.
    pub fn exited(&mut self) -> Option<ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// Wait up to `timeout` for the process to end by itself.
    pub fn wait_for(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(s) = self.exited() {
                return Some(s);
            }
            if Instant::now() >= deadline {
                return None;
            }
            // Short: a run waits here for every participant at its end.
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Kill the process (if still running) and reap it.
    pub fn kill(&mut self) {
        if self.exited().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }

    /// The last `lines` lines of the log, for error messages.
    pub fn log_tail(&self, lines: usize) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let all: Vec<&str> = text.lines().collect();
        all[all.len().saturating_sub(lines)..].join("\n")
    }
}

impl Drop for ChildProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_huge_page_tunable_is_added_to_the_callers_and_never_overrides_it() {
        assert_eq!(participant_tunables(None), "glibc.malloc.hugetlb=1");
        assert_eq!(participant_tunables(Some("")), "glibc.malloc.hugetlb=1");
        assert_eq!(
            participant_tunables(Some("glibc.malloc.arena_max=2")),
            "glibc.malloc.arena_max=2:glibc.malloc.hugetlb=1"
        );
        // A user's own choice, off included, is kept as it is.
        for own in [
            "glibc.malloc.hugetlb=0",
            "glibc.malloc.arena_max=2:glibc.malloc.hugetlb=2",
        ] {
            assert_eq!(participant_tunables(Some(own)), own);
        }
    }

    #[test]
    fn a_participant_process_sees_the_tunable_and_the_run_environment() {
        let dir = std::env::temp_dir().join(format!("tfsi-launch-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("env.log");
        let args: Vec<OsString> = vec![
            "-c".into(),
            "printf '%s|%s' \"$GLIBC_TUNABLES\" \"$TFSI_TEST_MARK\"".into(),
        ];
        let env = vec![("TFSI_TEST_MARK".to_string(), "seen".to_string())];
        let mut child =
            ChildProcess::spawn("probe", Path::new("/bin/sh"), &args, &env, &log).unwrap();
        let status = child.wait_for(Duration::from_secs(10)).expect("exits");
        assert!(status.success());
        let printed = std::fs::read_to_string(&log).unwrap();
        let expected = participant_tunables(std::env::var("GLIBC_TUNABLES").ok().as_deref());
        assert_eq!(printed, format!("{expected}|seen"));
        assert!(printed.contains("glibc.malloc.hugetlb="), "{printed}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
