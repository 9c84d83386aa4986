//! The rule that makes the OpenFOAM tests mandatory (support/openfoam_ready.rs),
//! in its own test binary because it changes the process environment.

#[path = "support/openfoam_ready.rs"]
#[allow(dead_code)] // check_openfoam: used by the OpenFOAM tests
mod support;

#[test]
fn set_and_not_zero_or_ci_means_required() {
    std::env::remove_var("CI");
    for (value, required) in [
        (None, false),
        (Some(""), false),
        (Some("0"), false),
        (Some("1"), true),
        (Some("yes"), true),
        (Some("true"), true),
    ] {
        match value {
            None => std::env::remove_var(support::ENV_REQUIRE),
            Some(v) => std::env::set_var(support::ENV_REQUIRE, v),
        }
        assert_eq!(support::openfoam_required(), required, "{value:?}");
    }
    std::env::remove_var(support::ENV_REQUIRE);
    std::env::set_var("CI", "true");
    assert!(support::openfoam_required());
    // Skipping without the requirement, failing with it.
    std::env::remove_var("CI");
    assert!(!support::ready_or_skip(&Err("no solver".into()), "probe"));
    std::env::set_var(support::ENV_REQUIRE, "1");
    let failed =
        std::panic::catch_unwind(|| support::ready_or_skip(&Err("no solver".into()), "probe"));
    let message = *failed.unwrap_err().downcast::<String>().unwrap();
    assert!(
        message.contains("no solver") && message.contains(support::ENV_REQUIRE),
        "{message}"
    );
    assert!(support::ready_or_skip(&Ok(()), "probe"));
}
