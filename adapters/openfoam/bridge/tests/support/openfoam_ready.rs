//! Whether the OpenFOAM tests can run, and what to do when they cannot: one
//! rule for the bridge's tests (adapters/openfoam/bridge/tests) and the
//! end-to-end tests (tests/tests/e2e_openfoam.rs, which include this file by
//! path).
//!
//! Rule (adapters/openfoam/README.md, "Tests"): OpenFOAM is required, and
//! its absence or a failed adapter build fails the test, when `CI` is set
//! or `TFSI_REQUIRE_OPENFOAM` is set to anything but empty or `0`;
//! otherwise such a test skips loudly and passes.

use std::path::Path;
use std::process::Command;

/// Env var that makes the OpenFOAM tests mandatory.
pub const ENV_REQUIRE: &str = "TFSI_REQUIRE_OPENFOAM";

/// Whether a missing OpenFOAM or adapter must fail the tests.
pub fn openfoam_required() -> bool {
    let required = std::env::var_os(ENV_REQUIRE).is_some_and(|v| !v.is_empty() && v != "0");
    required || std::env::var_os("CI").is_some()
}

/// OpenFOAM's solver on PATH and `adapter/build.sh build_args...`
/// succeeding, or why not.
pub fn check_openfoam(adapter: &Path, build_args: &[&str]) -> Result<(), String> {
    let found = Command::new("sh")
        .args(["-c", "command -v buoyantBoussinesqPimpleFoam"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !found {
        return Err("OpenFOAM is not installed: `apt-get install openfoam` \
                    (adapters/openfoam/build.sh and scripts/test.sh do it as root)"
            .to_string());
    }
    let out = Command::new(adapter.join("build.sh"))
        .args(build_args)
        .output()
        .map_err(|e| format!("cannot run adapters/openfoam/build.sh: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "adapters/openfoam/build.sh failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(())
}

/// `Ok` -> true; otherwise fail (required) or skip loudly (false).
pub fn ready_or_skip(check: &Result<(), String>, what: &str) -> bool {
    match check {
        Ok(()) => true,
        Err(why) if openfoam_required() => {
            panic!("{what} cannot run ({ENV_REQUIRE} is set or CI): {why}")
        }
        Err(why) => {
            eprintln!(
                "\n*** SKIPPING {what}: {why}. Set {ENV_REQUIRE}=1 to make this a failure ***\n"
            );
            false
        }
    }
}
