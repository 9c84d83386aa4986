//! Latency and throughput of one field exchange over zenoh on loopback,
//! against an in-process copy of the same data.
//!
//!     cargo run --release -p tfsi-protocol --example exchange_bench [-- N REPS]
//!
//! N doubles (default 1e6) travel coordinator -> participant in an advance
//! request; the participant answers either with nothing (one-way field) or
//! with the same field (echo: the data crosses twice). Median and 90th
//! percentile over REPS (default 30) after 3 warm-up rounds.

use std::thread;
use std::time::{Duration, Instant};

use tfsi_mesh::generate::{rectangle, Shape};
use tfsi_protocol::codec::{decode, encode};
use tfsi_protocol::{
    serve, AdvanceRequest, Coordinator, CoordinatorOptions, FieldData, FunctionSpace, Participant,
    ParticipantKind, Register, ServeOptions,
};

struct Bench {
    registration: Register,
}

impl Participant for Bench {
    fn registration(&self) -> Register {
        self.registration.clone()
    }
    fn advance(&mut self, req: &AdvanceRequest) -> Result<Vec<FieldData>, String> {
        // iteration 1 = echo, 0 = answer with nothing
        Ok(if req.iteration == 1 {
            req.inputs.clone()
        } else {
            Vec::new()
        })
    }
    fn commit(&mut self, _: u64, _: f64) -> Result<(), String> {
        Ok(())
    }
    fn finish(&mut self) -> Result<(), String> {
        Ok(())
    }
}

fn stats(mut samples: Vec<f64>) -> (f64, f64) {
    samples.sort_by(f64::total_cmp);
    let median = samples[samples.len() / 2];
    let p90 = samples[(samples.len() * 9) / 10];
    (median, p90)
}

fn measure(reps: usize, mut f: impl FnMut()) -> (f64, f64) {
    for _ in 0..3 {
        f();
    }
    stats(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

fn report(what: &str, bytes: usize, (median, p90): (f64, f64)) {
    println!(
        "{what:<44} median {:>9.3} ms  p90 {:>9.3} ms  {:>8.1} MB/s",
        median * 1e3,
        p90 * 1e3,
        bytes as f64 / median / 1e6
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args
        .get(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let reps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(30);
    let values: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
    let bytes = 8 * n;
    println!(
        "{n} doubles ({:.1} MB), {reps} repetitions",
        bytes as f64 / 1e6
    );

    report(
        "in-process copy (Vec clone)",
        bytes,
        measure(reps, || {
            std::hint::black_box(std::hint::black_box(&values).clone());
        }),
    );
    let request = |iteration| AdvanceRequest {
        step: 0,
        iteration,
        t: 0.0,
        dt: 1.0,
        inputs: vec![FieldData::new("temperature", 1, values.clone())],
    };
    let req = request(0);
    report(
        "encode + decode, no network",
        bytes,
        measure(reps, || {
            let b = encode(std::hint::black_box(&req)).unwrap();
            std::hint::black_box(decode::<AdvanceRequest>(&b).unwrap());
        }),
    );

    let run = format!("bench-{}", std::process::id());
    let c = Coordinator::open(&run, &CoordinatorOptions::default()).unwrap();
    let options = ServeOptions::new(c.endpoints().to_vec());
    let r = run.clone();
    let participant = thread::spawn(move || {
        let mesh = rectangle([0.0, 0.0], [1.0, 1.0], 2, 2, Shape::Quad).unwrap();
        let registration = Register::new(
            &r,
            "fluid",
            ParticipantKind::Fluid,
            &mesh,
            FunctionSpace::Cell,
            &["temperature"],
            &["temperature"],
        );
        serve(&options, &r, "fluid", Bench { registration })
    });
    c.wait_for_registrations(&["fluid"], Duration::from_secs(30))
        .unwrap();
    let h = c.participant("fluid").unwrap();
    let timeout = Duration::from_secs(60);

    let tiny = AdvanceRequest {
        step: 0,
        iteration: 0,
        t: 0.0,
        dt: 1.0,
        inputs: vec![FieldData::new("x", 1, vec![1.0])],
    };
    report(
        "zenoh round trip, 1 double (latency)",
        8,
        measure(reps, || {
            h.advance(&tiny, timeout).unwrap();
        }),
    );
    let one_way = request(0);
    report(
        "zenoh advance, field one way + empty reply",
        bytes,
        measure(reps, || {
            h.advance(&one_way, timeout).unwrap();
        }),
    );
    let echo = request(1);
    report(
        "zenoh advance, field echoed (bytes x2)",
        2 * bytes,
        measure(reps, || {
            let r = h.advance(&echo, timeout).unwrap();
            assert_eq!(r.outputs[0].values.len(), n);
        }),
    );
    h.finish("bench done", timeout).unwrap();
    participant.join().unwrap().unwrap();
    c.close().unwrap();
}
