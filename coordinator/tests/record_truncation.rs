//! A run record cut short still reads: everything in the chunks before the
//! break comes back, the rest is flagged as lost, and nothing panics.

mod record_common;

use record_common::*;
use tfsi_coordinator::record::{Recorder, RunRecord};

/// Where each flush's chunk ends, from the MCAP summary's chunk index
/// (read by the mcap crate, not by our reader): a flush writes its chunk
/// then the chunk's message indexes, so the chunk of the flush that ended
/// at `flush_end` is the last one starting before it.
fn chunk_ends(full: &[u8], flush_ends: &[u64]) -> Vec<u64> {
    let summary = mcap::Summary::read(full).unwrap().unwrap();
    let chunks: Vec<(u64, u64)> = summary
        .chunk_indexes
        .iter()
        .map(|c| (c.chunk_start_offset, c.chunk_start_offset + c.chunk_length))
        .collect();
    flush_ends
        .iter()
        .map(|&f| {
            chunks
                .iter()
                .filter(|c| c.0 < f)
                .map(|c| c.1)
                .max()
                .unwrap()
        })
        .collect()
}

/// Iterations, field frames and steps a reader must recover from a file
/// cut at `cut`: exactly those whose chunk is complete before it.
fn expected(iteration_chunks: &[u64], step_chunks: &[u64], cut: u64) -> (usize, usize, usize) {
    let its = iteration_chunks.iter().filter(|&&e| e <= cut).count();
    let steps = step_chunks.iter().filter(|&&e| e <= cut).count();
    // Five field frames belong to each iteration, in its chunk.
    (its, 5 * its, steps)
}

fn check_prefix(back: &RunRecord, run: &Run) {
    for (got, want) in back.iterations.iter().zip(&run.iterations) {
        assert!(same_iteration(got, want));
    }
    for (got, want) in back.fields.iter().zip(&run.fields) {
        assert_eq!((got.step, got.iteration), (want.step, want.iteration));
        assert_eq!(got.field, want.field);
        assert_eq!(bits(&got.values), bits(&want.values));
    }
    assert_eq!(back.steps[..], run.steps[..back.steps.len()]);
}

#[test]
fn cut_at_any_offset_recovers_every_chunk_before_the_cut() {
    let dir = dir("record_truncation");
    let (run, rec) = write_run(&dir, None);
    rec.unwrap().finish().unwrap();
    let full = std::fs::read(dir.join("run.mcap")).unwrap();
    let data_end = *run.step_ends.last().unwrap();
    let iteration_chunks = chunk_ends(&full, &run.iteration_ends);
    let step_chunks = chunk_ends(&full, &run.step_ends);
    // One chunk per flush, each ending before its flush does.
    assert_eq!(
        mcap::Summary::read(&full)
            .unwrap()
            .unwrap()
            .chunk_indexes
            .len(),
        3 + run.iteration_ends.len() + run.step_ends.len()
    );
    for (c, f) in iteration_chunks.iter().zip(&run.iteration_ends) {
        assert!(c < f);
    }

    // Every chunk boundary and its neighbours, a sweep through the whole
    // file (mid-chunk cuts included), and the footer region.
    let mut cuts: Vec<u64> = (0..8).collect();
    for &e in run
        .iteration_ends
        .iter()
        .chain(&run.step_ends)
        .chain(&iteration_chunks)
        .chain(&step_chunks)
    {
        cuts.extend([e - 9, e - 1, e, e + 1, e + 17]);
    }
    cuts.extend((0..full.len() as u64).step_by(251));
    cuts.extend(data_end..(data_end + 40).min(full.len() as u64));
    cuts.push(full.len() as u64 - 1);
    cuts.sort();
    cuts.dedup();

    let cut_path = dir.join("cut.mcap");
    let mut mid_chunk = 0;
    for &cut in &cuts {
        std::fs::write(&cut_path, &full[..cut as usize]).unwrap();
        let back = RunRecord::read(&cut_path)
            .unwrap_or_else(|e| panic!("cut at {cut} of {}: {e}", full.len()));
        assert!(back.is_truncated(), "cut at {cut} not flagged");
        let t = back.truncation.as_ref().unwrap();
        assert_eq!(t.file_len, cut);
        let (its, frames, steps) = expected(&iteration_chunks, &step_chunks, cut);
        assert_eq!(
            (back.iterations.len(), back.fields.len(), back.steps.len()),
            (its, frames, steps),
            "cut at {cut}: {}",
            t.reason
        );
        check_prefix(&back, &run);
        if cut >= 8 {
            assert!(
                t.reason.contains(&format!("{} messages", back.messages)),
                "{}",
                t.reason
            );
        }
        let inside = iteration_chunks
            .iter()
            .chain(&step_chunks)
            .any(|&e| cut < e && cut > e - 200);
        mid_chunk += inside as usize;
    }
    assert!(mid_chunk > 10, "too few mid-chunk cuts: {mid_chunk}");

    // The whole file is not truncated; the config and meshes come first.
    let back = RunRecord::read(&dir.join("run.mcap")).unwrap();
    assert!(!back.is_truncated());
    std::fs::write(&cut_path, &full[..run.iteration_ends[0] as usize]).unwrap();
    let back = RunRecord::read(&cut_path).unwrap();
    assert_eq!(back.config.as_deref(), Some(CONFIG));
    assert_eq!(back.meshes.len(), 2);
}

#[test]
fn a_crash_mid_iteration_loses_only_that_iteration() {
    let dir = dir("record_crash");
    // Five complete iterations, then the sixth's fields are in flight.
    let (run, rec) = write_run(&dir, Some(5));
    let mut rec = rec.unwrap();
    // Larger than the write buffer, so part of the open chunk reaches the
    // file before the "crash".
    let big = values(7, 40_000);
    rec.fields("fluid", 1, 2, 0.2, &[("velocity", 2, &big)])
        .unwrap();
    // The process dies: no destructor, no footer, no buffer flush.
    std::mem::forget(rec);

    let path = dir.join("run.mcap");
    let on_disk = std::fs::metadata(&path).unwrap().len();
    assert!(
        on_disk > run.iteration_ends[4] + 65_536,
        "the in-flight chunk should be partly on disk ({on_disk} bytes)"
    );
    let back = RunRecord::read(&path).unwrap();
    assert!(back.is_truncated());
    assert_eq!(back.iterations.len(), 5);
    assert_eq!(back.fields.len(), 25);
    assert_eq!(back.steps.len(), 1);
    check_prefix(&back, &run);
}

#[test]
fn a_recorder_dropped_without_finish_leaves_a_complete_file() {
    let dir = dir("record_drop");
    let (run, rec) = write_run(&dir, Some(4));
    // Dropped on an error path (e.g. a participant died): the MCAP writer
    // finishes the file as it goes.
    drop(rec);
    let back = RunRecord::read(&dir.join("run.mcap")).unwrap();
    assert!(!back.is_truncated(), "{:?}", back.truncation);
    assert_eq!(back.iterations.len(), 4);
    check_prefix(&back, &run);
}

#[test]
fn empty_and_tiny_files() {
    let dir = dir("record_tiny");
    let p = dir.join("run.mcap");
    std::fs::write(&p, b"").unwrap();
    let back = RunRecord::read(&p).unwrap();
    assert!(back.is_truncated());
    assert_eq!(back.messages, 0);
    // A recorder that crashed right after creation.
    let rec = Recorder::create(&p).unwrap();
    std::mem::forget(rec);
    let back = RunRecord::read(&p).unwrap();
    assert!(back.is_truncated());
    assert!(back.config.is_none() && back.iterations.is_empty());
}
