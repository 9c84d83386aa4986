//! `coordinator check`: validate a case without running it. The
//! coordinator's own sections are checked here; `[solid]` and `[fluid]` are
//! checked by the participants' own `check` commands on the configs `up`
//! would write, so the messages are theirs (key names and all).

use std::path::Path;
use std::process::Command;

use crate::launch::find_executable;
use crate::run::prepare;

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
        for (section, program, file) in [
            ("[solid]", "tfsi-solid", &prepared.solid_config),
            ("[fluid]", "tfsi-fluid", &prepared.fluid_config),
        ] {
            let exe = find_executable(program).map_err(|e| e.to_string())?;
            let out = Command::new(&exe)
                .arg("check")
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
