//! The bridge without OpenFOAM: a test thread plays the functionObject,
//! a test coordinator sends requests over loopback. Checks the cell order
//! (registered vs OpenFOAM), chi = weight / area, input validation, and that
//! the session's end reaches the OpenFOAM side as an error, and the heat
//! balance and temperature bounds reach the coordinator.

use std::time::Duration;

use tfsi_openfoam_bridge::{from_polygons, AdvanceOutputs, Bridge, Reply, Request};
use tfsi_protocol::{
    AdvanceRequest, Coordinator, CoordinatorOptions, FieldData, FunctionSpace, HeatBalance,
    ParticipantKind, ServeOptions,
};

/// Two OpenFOAM cells: a triangle (cell 0, area 0.5) and a clockwise unit
/// square (cell 1): registered order is square first.
fn cells() -> tfsi_openfoam_bridge::FoamCells {
    let xy = [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 2.0, 0.0];
    from_polygons(&xy, &[0, 3, 7], &[1, 4, 2, 0, 3, 2, 1]).unwrap()
}

fn inputs(weight: [f64; 2]) -> Vec<FieldData> {
    vec![
        FieldData::new("penalty_weight", 1, weight.to_vec()),
        FieldData::new("solid_velocity", 2, vec![1.0, 2.0, 3.0, 4.0]),
        FieldData::new("solid_temperature", 1, vec![300.0, 310.0]),
        FieldData::new("solid_fraction", 1, vec![0.25, 1.0]),
        FieldData::new("reference_temperature", 1, vec![305.0]),
    ]
}

#[test]
fn requests_reach_the_solver_thread_in_its_cell_order_and_answers_come_back() {
    let run = format!("bridge{}", std::process::id());
    let coordinator = Coordinator::open(&run, &CoordinatorOptions::default()).unwrap();
    let options = ServeOptions::new(coordinator.endpoints().to_vec());
    let mut bridge = Bridge::start(cells(), options, &run, "fluid").unwrap();

    // The "OpenFOAM thread": echo the inputs as outputs, in its own order.
    let foam = std::thread::spawn(move || {
        let mut seen = Vec::new();
        loop {
            match bridge.next_request() {
                Ok(Request::Advance(a)) => {
                    seen.push(a.clone());
                    if a.iteration == 1 {
                        bridge.fail("solver diverged".into()).unwrap();
                        continue;
                    }
                    bridge
                        .reply(Reply::Advance(Ok(AdvanceOutputs {
                            velocity: a.velocity.clone(),
                            temperature: a.temperature.clone(),
                            pressure: a.chi.clone(),
                            heat_balance: Some(HeatBalance {
                                stored: 4.0,
                                boundary: 3.0,
                                source: 2.0,
                                exchanged: -1.0,
                            }),
                            temperature_bounds: Some((290.0, 310.0)),
                            solve_seconds: 0.0,
                            adapter_seconds: 0.0,
                        })))
                        .unwrap();
                }
                Ok(Request::Commit { .. }) => bridge.reply(Reply::Done(Ok(()))).unwrap(),
                Ok(Request::Finish) => {
                    bridge.reply(Reply::Done(Ok(()))).unwrap();
                    let summary = bridge.join().unwrap();
                    return (seen, summary);
                }
                Err(e) => panic!("{e}"),
            }
        }
    });

    let reg = coordinator
        .wait_for_registrations(&["fluid"], Duration::from_secs(20))
        .unwrap()
        .remove(0);
    assert_eq!(reg.kind, ParticipantKind::Fluid);
    assert_eq!(reg.space, FunctionSpace::Cell);
    assert_eq!(reg.mesh.n_cells(), 2);
    let fluid = coordinator.participant("fluid").unwrap();
    let t = Duration::from_secs(20);

    // Registered cell 0 is the square (OpenFOAM cell 1), half covered.
    let req = AdvanceRequest {
        step: 0,
        iteration: 0,
        t: 0.0,
        dt: 0.1,
        inputs: inputs([0.5, 0.1]),
    };
    let out = fluid.advance(&req, t).unwrap().outputs;
    let get = |n: &str| out.iter().find(|f| f.name == n).unwrap().values.clone();
    assert_eq!(get("velocity"), vec![1.0, 2.0, 3.0, 4.0]);
    assert_eq!(get("temperature"), vec![300.0, 310.0]);
    assert_eq!(get("pressure"), vec![0.5, 0.2], "chi = weight / area");
    // The diagnostics travel as the protocol's optional fields.
    let balance = HeatBalance::from_fields(&out).expect("a heat balance");
    assert_eq!((balance.stored, balance.exchanged), (4.0, -1.0));
    assert_eq!(balance.imbalance(), 0.0);
    assert_eq!(
        tfsi_protocol::diagnostics::bounds_from_fields(&out),
        Some((290.0, 310.0))
    );

    // A failure inside the solver comes back as Failed with its message.
    let mut again = req.clone();
    again.iteration = 1;
    let err = fluid.advance(&again, t).unwrap_err().to_string();
    assert!(
        err.contains("solver diverged") && err.contains("fluid"),
        "{err}"
    );

    // Bad inputs are refused before they reach the solver.
    let mut bad = req.clone();
    bad.iteration = 2;
    bad.inputs = inputs([1.5, 0.0]);
    let err = fluid.advance(&bad, t).unwrap_err().to_string();
    assert!(err.contains("penalty_weight of cell 0"), "{err}");
    bad.inputs = inputs([f64::NAN, 0.0]);
    let err = fluid.advance(&bad, t).unwrap_err().to_string();
    assert!(err.contains("not finite"), "{err}");
    bad.inputs = inputs([0.5, 0.1]);
    bad.inputs.retain(|f| f.name != "solid_fraction");
    let err = fluid.advance(&bad, t).unwrap_err().to_string();
    assert!(err.contains("solid_fraction"), "{err}");
    bad.inputs = inputs([0.5, 0.1]);
    bad.inputs.last_mut().unwrap().values = vec![f64::INFINITY];
    let err = fluid.advance(&bad, t).unwrap_err().to_string();
    assert!(err.contains("reference_temperature"), "{err}");

    fluid.commit(0, 0.1, t).unwrap();
    fluid.finish("done", t).unwrap();
    let (seen, summary) = foam.join().unwrap();
    assert_eq!(seen.len(), 2, "refused inputs never reach the solver");
    assert_eq!(seen[0].chi, vec![0.2, 0.5]);
    assert_eq!(seen[0].velocity, vec![3.0, 4.0, 1.0, 2.0]);
    assert_eq!(seen[0].fraction, vec![1.0, 0.25]);
    assert_eq!(seen[0].reference_temperature, 305.0);
    assert_eq!(summary.commits, 1);
}

#[test]
fn a_lost_coordinator_ends_the_wait_with_an_error() {
    let run = format!("lost{}", std::process::id());
    let coordinator = Coordinator::open(&run, &CoordinatorOptions::default()).unwrap();
    let mut options = ServeOptions::new(coordinator.endpoints().to_vec());
    options.coordinator_lost_after = Duration::from_millis(1500);
    let mut bridge = Bridge::start(cells(), options, &run, "fluid").unwrap();
    coordinator
        .wait_for_registrations(&["fluid"], Duration::from_secs(20))
        .unwrap();
    coordinator.close().unwrap();
    let err = bridge.next_request().unwrap_err().to_string();
    assert!(err.contains("coordinator"), "{err}");
}
