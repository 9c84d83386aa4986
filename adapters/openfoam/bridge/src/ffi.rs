//! The C ABI the OpenFOAM functionObject calls (declared in
//! `adapters/openfoam/src/tfsiBridge.h`). One bridge per process, used from
//! the OpenFOAM master thread only. Every function returns 0 on success or
//! a negative code with a message in the caller's buffer; nothing unwinds
//! across the boundary.

use std::ffi::{c_char, CStr};
use std::sync::Mutex;

use tfsi_protocol::HeatBalance;

use crate::bridge::{AdvanceOutputs, Bridge, Reply, Request, DIM};
use crate::cells::from_polygons;
use crate::output::{CellState, OutputSettings, ENV_OUTPUT};

static BRIDGE: Mutex<Option<Bridge>> = Mutex::new(None);

pub const TFSI_ADVANCE: i32 = 1;
pub const TFSI_COMMIT: i32 = 2;
pub const TFSI_FINISH: i32 = 3;
pub const TFSI_ERROR: i32 = -1;

/// The scalars of a request; arrays are copied into caller buffers.
#[repr(C)]
pub struct TfsiRequest {
    pub kind: i32,
    pub iteration: u32,
    pub step: u64,
    pub t: f64,
    pub dt: f64,
    /// K the heat balance counts advected heat from (0 if not sent).
    pub reference_temperature: f64,
}

fn write_message(buf: *mut c_char, len: usize, message: &str) {
    if buf.is_null() || len == 0 {
        return;
    }
    let bytes = message.as_bytes();
    let n = bytes.len().min(len - 1);
    // SAFETY: the caller provides `len` writable bytes at `buf`.
    unsafe {
        std::ptr::copy_nonoverlapping(bytes.as_ptr(), buf as *mut u8, n);
        *buf.add(n) = 0;
    }
}

fn with_bridge<T>(f: impl FnOnce(&mut Bridge) -> Result<T, String>) -> Result<T, String> {
    let mut guard = BRIDGE
        .lock()
        .map_err(|_| "the bridge state is poisoned".to_string())?;
    let bridge = guard
        .as_mut()
        .ok_or_else(|| "the bridge is not started (tfsi_bridge_start)".to_string())?;
    f(bridge)
}

/// SAFETY helper: a slice from a C pointer, empty when `n == 0`.
unsafe fn slice<'a, T>(p: *const T, n: usize) -> Result<&'a [T], String> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err("a null array pointer".to_string());
    }
    Ok(std::slice::from_raw_parts(p, n))
}

fn init_logging() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init();
}

/// Build the registration mesh from the cells' polygons (x, y per point;
/// cell c = nodes[offsets[c]..offsets[c+1]]) and start serving.
///
/// # Safety
/// The pointers must reference arrays of the stated lengths
/// (`points_xy`: 2 n_points, `offsets`: n_cells + 1, `nodes`: offsets[n_cells]),
/// and `err` must have `err_len` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn tfsi_bridge_start(
    n_points: u64,
    points_xy: *const f64,
    n_cells: u64,
    offsets: *const u64,
    nodes: *const u64,
    err: *mut c_char,
    err_len: usize,
) -> i32 {
    init_logging();
    let result = (|| -> Result<(), String> {
        let xy = slice(points_xy, 2 * n_points as usize)?;
        let offsets = slice(offsets, n_cells as usize + 1)?;
        let n_nodes = *offsets.last().unwrap_or(&0) as usize;
        let nodes = slice(nodes, n_nodes)?;
        let offsets: Vec<usize> = offsets.iter().map(|&o| o as usize).collect();
        let nodes: Vec<usize> = nodes.iter().map(|&o| o as usize).collect();
        let cells = from_polygons(xy, &offsets, &nodes).map_err(|e| e.to_string())?;
        let mut guard = BRIDGE
            .lock()
            .map_err(|_| "the bridge state is poisoned".to_string())?;
        if guard.is_some() {
            return Err("the bridge is already started in this process".to_string());
        }
        *guard = Some(Bridge::start_from_env(cells).map_err(|e| e.to_string())?);
        Ok(())
    })();
    match result {
        Ok(()) => 0,
        Err(m) => {
            write_message(err, err_len, &m);
            TFSI_ERROR
        }
    }
}

/// If `TFSI_FLUID_OUTPUT` names a directory, start `DIR/fluid.pvd` and
/// write the initial state (velocity 2 n_cells, temperature (K) and pressure
/// (Pa) n_cells each, OpenFOAM order) at time `t`; afterwards every
/// `write_every`-th committed step and the last one are written. `density`
/// (kg/m³), `specific_heat` (J/(kg K)) and `penalty_relaxation_time` (s)
/// scale the penalty densities (0: not written). Returns 1 if a series was
/// started, 0 if the variable is unset.
///
/// # Safety
/// Arrays as described, `err` with `err_len` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn tfsi_bridge_start_output(
    n_cells: u64,
    velocity: *const f64,
    temperature: *const f64,
    pressure: *const f64,
    t: f64,
    write_every: u64,
    density: f64,
    specific_heat: f64,
    penalty_relaxation_time: f64,
    err: *mut c_char,
    err_len: usize,
) -> i32 {
    let n = n_cells as usize;
    let result = (|| -> Result<i32, String> {
        let Some(dir) = std::env::var_os(ENV_OUTPUT).filter(|d| !d.is_empty()) else {
            return Ok(0);
        };
        let initial = CellState::fluid_only(
            slice(velocity, DIM * n)?.to_vec(),
            slice(temperature, n)?.to_vec(),
            slice(pressure, n)?.to_vec(),
        );
        let settings = OutputSettings {
            write_every,
            density,
            specific_heat,
            penalty_relaxation_time,
        };
        with_bridge(|b| {
            if b.n_cells() != n {
                return Err(format!(
                    "initial state for {n} cells, the bridge registered {}",
                    b.n_cells()
                ));
            }
            b.start_output(std::path::Path::new(&dir), settings, t, &initial)
                .map_err(|e| e.to_string())
        })?;
        Ok(1)
    })();
    match result {
        Ok(k) => k,
        Err(m) => {
            write_message(err, err_len, &m);
            TFSI_ERROR
        }
    }
}

/// Block until the next request. Returns its kind (TFSI_ADVANCE,
/// TFSI_COMMIT, TFSI_FINISH) or TFSI_ERROR with the reason in `err` (the
/// session ended). For an advance, the per-cell inputs are copied to the
/// buffers: chi, temperature and fraction n_cells each, velocity 2 n_cells.
///
/// # Safety
/// Buffers as described, `err` with `err_len` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn tfsi_bridge_wait(
    request: *mut TfsiRequest,
    n_cells: u64,
    chi: *mut f64,
    velocity: *mut f64,
    temperature: *mut f64,
    fraction: *mut f64,
    err: *mut c_char,
    err_len: usize,
) -> i32 {
    let result = with_bridge(|b| {
        if b.n_cells() != n_cells as usize {
            return Err(format!(
                "buffers for {n_cells} cells, the bridge registered {}",
                b.n_cells()
            ));
        }
        if request.is_null() {
            return Err("a null request pointer".to_string());
        }
        let r = b.next_request().map_err(|e| e.to_string())?;
        let out = &mut *request;
        out.iteration = 0;
        out.step = 0;
        out.t = 0.0;
        out.dt = 0.0;
        out.reference_temperature = 0.0;
        Ok(match r {
            Request::Advance(inputs) => {
                let n = n_cells as usize;
                for (src, dst, len) in [
                    (&inputs.chi, chi, n),
                    (&inputs.velocity, velocity, DIM * n),
                    (&inputs.temperature, temperature, n),
                    (&inputs.fraction, fraction, n),
                ] {
                    if len > 0 {
                        if dst.is_null() {
                            return Err("a null input buffer".to_string());
                        }
                        std::ptr::copy_nonoverlapping(src.as_ptr(), dst, len);
                    }
                }
                out.step = inputs.step;
                out.iteration = inputs.iteration;
                out.t = inputs.t;
                out.dt = inputs.dt;
                out.reference_temperature = inputs.reference_temperature;
                TFSI_ADVANCE
            }
            Request::Commit { step, t } => {
                out.step = step;
                out.t = t;
                TFSI_COMMIT
            }
            Request::Finish => TFSI_FINISH,
        })
    });
    match result {
        Ok(kind) => {
            if let Some(out) = request.as_mut() {
                out.kind = kind;
            }
            kind
        }
        Err(m) => {
            write_message(err, err_len, &m);
            if let Some(out) = request.as_mut() {
                out.kind = TFSI_ERROR;
            }
            TFSI_ERROR
        }
    }
}

/// Answer the pending advance: velocity 2 n_cells, temperature (K) and
/// pressure (Pa) n_cells each, in OpenFOAM order; the step's heat balance
/// (4 values: stored, boundary, source, exchanged, W per unit depth) and
/// the bounds of the temperature data (2 values, K), each sent when not
/// null.
///
/// # Safety
/// Arrays as described, `err` with `err_len` writable bytes.
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn tfsi_bridge_reply_advance(
    n_cells: u64,
    velocity: *const f64,
    temperature: *const f64,
    pressure: *const f64,
    heat_balance: *const f64,
    temperature_bounds: *const f64,
    solve_seconds: f64,
    adapter_seconds: f64,
    err: *mut c_char,
    err_len: usize,
) -> i32 {
    let n = n_cells as usize;
    let result = (|| {
        let heat_balance = (!heat_balance.is_null())
            .then(|| slice(heat_balance, 4))
            .transpose()?
            .map(|b| HeatBalance {
                stored: b[0],
                boundary: b[1],
                source: b[2],
                exchanged: b[3],
            });
        let temperature_bounds = (!temperature_bounds.is_null())
            .then(|| slice(temperature_bounds, 2))
            .transpose()?
            .map(|b| (b[0], b[1]));
        let outputs = AdvanceOutputs {
            velocity: slice(velocity, DIM * n)?.to_vec(),
            temperature: slice(temperature, n)?.to_vec(),
            pressure: slice(pressure, n)?.to_vec(),
            heat_balance,
            temperature_bounds,
            solve_seconds,
            adapter_seconds,
        };
        with_bridge(|b| {
            b.reply(Reply::Advance(Ok(outputs)))
                .map_err(|e| e.to_string())
        })
    })();
    finish_call(result, err, err_len)
}

/// Answer the pending commit or finish with success.
///
/// # Safety
/// `err` with `err_len` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn tfsi_bridge_reply_ok(err: *mut c_char, err_len: usize) -> i32 {
    let result = with_bridge(|b| b.reply(Reply::Done(Ok(()))).map_err(|e| e.to_string()));
    finish_call(result, err, err_len)
}

/// Answer the pending request (any kind) with a failure and this message.
///
/// # Safety
/// `message` is a NUL-terminated string; `err` with `err_len` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn tfsi_bridge_reply_failed(
    message: *const c_char,
    err: *mut c_char,
    err_len: usize,
) -> i32 {
    let text = if message.is_null() {
        "OpenFOAM failed without a message".to_string()
    } else {
        CStr::from_ptr(message).to_string_lossy().into_owned()
    };
    let result = with_bridge(|b| b.fail(text).map_err(|e| e.to_string()));
    finish_call(result, err, err_len)
}

/// After the finish reply: wait for the session to close, release the bridge.
///
/// # Safety
/// `err` with `err_len` writable bytes.
#[no_mangle]
pub unsafe extern "C" fn tfsi_bridge_join(err: *mut c_char, err_len: usize) -> i32 {
    let result = (|| {
        let bridge = BRIDGE
            .lock()
            .map_err(|_| "the bridge state is poisoned".to_string())?
            .take()
            .ok_or_else(|| "the bridge is not started".to_string())?;
        let summary = bridge.join().map_err(|e| e.to_string())?;
        tracing::info!(
            advances = summary.advances,
            commits = summary.commits,
            failures = summary.failures,
            "coupling session closed"
        );
        Ok(())
    })();
    finish_call(result, err, err_len)
}

fn finish_call(result: Result<(), String>, err: *mut c_char, err_len: usize) -> i32 {
    match result {
        Ok(()) => 0,
        Err(m) => {
            write_message(err, err_len, &m);
            TFSI_ERROR
        }
    }
}
