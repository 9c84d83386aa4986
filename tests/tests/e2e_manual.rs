//! `[network] launch = "manual"`: the coordinator waits for participants
//! started by hand (or on other hosts) with the commands it prints.

mod common;
use common::*;

#[test]
fn participants_started_by_hand_complete_the_run_as_spawned_ones_do() {
    let text = transient_two_blocks(2);
    let manual = up_manual("manual", &text, "");
    let run = manual.run.clone();
    // Start them as a user would, from the printed lines.
    assert_eq!(manual.solid.program, "tfsi-solid");
    assert_eq!(manual.fluid.program, "tfsi-fluid");
    let mut solid = manual.solid.spawn(&run.join("solid-by-hand.log"));
    let mut fluid = manual.fluid.spawn(&run.join("fluid-by-hand.log"));
    let (status, err) = manual.wait();
    assert!(status.success(), "{err}");
    assert!(solid.wait().unwrap().success(), "solid exit");
    assert!(fluid.wait().unwrap().success(), "fluid exit");
    for pvd in ["solid.pvd", "fluid.pvd"] {
        assert!(run.join(pvd).is_file(), "{pvd} missing");
    }
    // The same case launched by the coordinator gives the same steps, bit
    // for bit (the same processes, only started differently).
    let (out, spawned) = up("manual-reference", &text);
    assert!(out.status.success(), "{}", stderr(&out));
    let a = std::fs::read_to_string(run.join("steps.csv")).unwrap();
    let b = std::fs::read_to_string(spawned.join("steps.csv")).unwrap();
    assert_eq!(a.lines().count(), 3, "{a}");
    assert_eq!(a, b);
    let (_, t_manual, _) = last_fields(&run, "fluid", "temperature");
    let (_, t_spawned, _) = last_fields(&spawned, "fluid", "temperature");
    assert_eq!(t_manual, t_spawned);
    eprintln!("manual launch: 2 steps, steps.csv identical to the spawned run");
}
