//! `coordinator check`: validate a case without running it. The
//! coordinator's own sections are checked here; `[solid]` and `[fluid]` are
//! checked by the participants' own `check` commands on the configs `up`
//! would write, so the messages are theirs (key names and all): among them
//! the refusals of set-ups whose linear systems are singular.

use std::path::Path;
use std::process::Command;

use crate::launch::find_executable;
use crate::run::{prepare, OpenFoamLaunch};

pub fn check(config: &Path) -> Result<String, String> {
    let scratch = std::env::temp_dir().join(format!("tfsi-check-{}", std::process::id()));
    let result = (|| {
        let prepared = prepare(config, Some(&scratch)).map_err(|e| e.to_string())?;
        let mut report = vec![format!(
            "{}: [run], [coupling], [network] ok ({} steps of {} s, fluid backend {})",
            config.display(),
            prepared.config.n_steps(),
            prepared.config.run.dt,
            prepared.config.fluid_backend()
        )];
        // The fluid is checked as a participant: the solid's penalty holds
        // its temperature where they overlap, which a standalone check of
        // a steady energy equation without a temperature boundary refuses.
        let mut participants = vec![("[solid]", "tfsi-solid", &prepared.solid_config, None)];
        match &prepared.openfoam {
            None => participants.push((
                "[fluid]",
                "tfsi-fluid",
                &prepared.fluid_config,
                Some("--coupled"),
            )),
            Some(foam) => report.push(check_openfoam(foam, &prepared.fluid_config)?),
        }
        for (section, program, file, flag) in participants {
            let exe = find_executable(program).map_err(|e| e.to_string())?;
            let out = Command::new(&exe)
                .arg("check")
                .args(flag)
                .arg(file)
                .output()
                .map_err(|e| format!("cannot run {}: {e}", exe.display()))?;
            let text = String::from_utf8_lossy(&out.stderr).to_string()
                + &String::from_utf8_lossy(&out.stdout);
            let text = text.replace(
                &file.display().to_string(),
                &format!("{} {section}", config.display()),
            );
            if !out.status.success() {
                return Err(format!("{section}: {}", text.trim()));
            }
            report.push(format!("{section} ok: {}", text.trim()));
        }
        Ok(report.join("\n"))
    })();
    let _ = std::fs::remove_dir_all(&scratch);
    result
}

/// An OpenFOAM fluid: the template was prepared (placeholders all set) by
/// `prepare`; here OpenFOAM must be installed and the template's mesh must
/// build (or, with [fluid] mesh, the written one pass checkMesh). The
/// adapter library is reported, not built (`up` builds it).
fn check_openfoam(foam: &OpenFoamLaunch, case: &Path) -> Result<String, String> {
    if !crate::openfoam::solver_installed() {
        return Err(format!(
            "[fluid]: backend = \"openfoam\" but OpenFOAM is not installed (no buoyantBoussinesqPimpleFoam on PATH); apt-get install openfoam, or run {} as root",
            foam.adapter.join("build.sh").display()
        ));
    }
    // The grid: the template's blockMesh, or the polyMesh `prepare` wrote
    // from [fluid] mesh, which OpenFOAM's own checkMesh then judges.
    let (utility, count_prefix, grid) = match foam.fluid.polymesh {
        None => (
            "blockMesh",
            "nCells:",
            format!(
                "the OpenFOAM template {}",
                foam.fluid.template_dir.display()
            ),
        ),
        Some(_) => (
            "checkMesh",
            "cells:",
            "the polyMesh written from [fluid] mesh".to_string(),
        ),
    };
    let out = Command::new(utility)
        .arg("-case")
        .arg(case)
        .env(
            "WM_PROJECT_DIR",
            std::env::var_os("WM_PROJECT_DIR").unwrap_or_else(|| "/usr/share/openfoam".into()),
        )
        .output()
        .map_err(|e| format!("[fluid]: cannot run {utility}: {e}"))?;
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        let tail: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        return Err(format!(
            "[fluid]: {utility} failed on {grid}:\n{}",
            tail[tail.len().saturating_sub(12)..].join("\n")
        ));
    }
    let cells = text
        .lines()
        .find_map(|l| l.trim().strip_prefix(count_prefix))
        .map(|n| n.trim().to_string())
        .unwrap_or_else(|| "?".into());
    let lib = crate::openfoam::library_path();
    let lib_state = if lib.is_file() {
        format!("adapter library {}", lib.display())
    } else {
        format!(
            "adapter library {} not built yet (`up` builds it with adapters/openfoam/build.sh, minutes the first time)",
            lib.display()
        )
    };
    // The solver of solid_dilatation: `up` builds it, unless
    // TFSI_OPENFOAM_LIB_DIR names the user's own folder (then it must be
    // there, beside the library, or the run cannot start).
    let solver_state = if !foam.fluid.solid_dilatation() {
        String::new()
    } else {
        let solver = crate::openfoam::dilatation_solver_path();
        if solver.is_file() {
            format!(", solver (solid_dilatation) {}", solver.display())
        } else if std::env::var_os("TFSI_OPENFOAM_LIB_DIR").is_some() {
            return Err(format!(
                "[fluid.overlap] solid_dilatation = true needs {}, which is missing (TFSI_OPENFOAM_LIB_DIR is set, so `up` will not build it; adapters/openfoam/build.sh does)",
                solver.display()
            ));
        } else {
            format!(
                ", solver (solid_dilatation) {} not built yet (`up` builds it with adapters/openfoam/build.sh)",
                solver.display()
            )
        }
    };
    Ok(format!(
        "[fluid] ok: OpenFOAM template {} ({cells} cells, {} process{}), {lib_state}{solver_state}",
        foam.fluid.template_dir.display(),
        foam.fluid.processes,
        if foam.fluid.processes == 1 { "" } else { "es" }
    ))
}
