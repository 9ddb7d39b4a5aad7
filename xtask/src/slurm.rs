//! `cargo xtask experiment --launcher slurm`: the grid as one Slurm job array, one task per run, each task
//! running the run's commands from a script of its own; waiting on the array, and what each task did.
//!
//! Everything a task leaves is in the experiment folder, which the login node and the compute nodes share:
//! `runs/<id>.logs/run.sh` (the run's commands), and, written by the task, `node` (the host it ran on), `task`
//! (its Slurm id), `commands.tsv` (step, seconds, exit status per command) and `done` (the script's checksum,
//! once every command succeeded). A run is complete when `done` holds the checksum of the script the same
//! command line writes now; a resubmission includes only the others, and a run whose training was cut off
//! (cancelled, out of time) continues from its checkpoint with `mosyn train --resume`.
//!
//! The task states come from `sacct` where the cluster keeps accounting; where it does not (`sacct` says
//! "accounting storage is disabled"), from those files and the task's Slurm output (`runs/slurm-<job>_<i>.out`,
//! where Slurm writes "CANCELLED" or "DUE TO TIME LIMIT").

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use mosyn_experiment::{SlurmRecord, SlurmTask};

use crate::progress::fmt_secs;
use crate::write_file;

/// The cluster's choices, passed through to `sbatch` (`cargo xtask experiment --launcher slurm`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SlurmOptions {
    /// Slurm: the partition.
    #[arg(long)]
    pub partition: Option<String>,
    /// Slurm: each task's time limit (sbatch's --time, e.g. 2:00:00).
    #[arg(long)]
    pub time: Option<String>,
    /// Slurm: CPUs per task (each run's RAYON_NUM_THREADS); 1 by default.
    #[arg(long)]
    pub cpus_per_task: Option<usize>,
    /// Slurm: memory per task (sbatch's --mem, e.g. 4G).
    #[arg(long)]
    pub mem: Option<String>,
    /// Slurm: the account to charge.
    #[arg(long)]
    pub account: Option<String>,
    /// Slurm: one more sbatch option, as an #SBATCH line (repeatable: --sbatch-arg=--qos=short).
    #[arg(long = "sbatch-arg", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
    /// Slurm: submit and return; `--report DIR` writes the report once the tasks are done.
    #[arg(long)]
    pub no_wait: bool,
}

/// One run of the grid as the launcher sees it.
#[derive(Debug, Clone)]
pub struct RunJob {
    pub id: String,
    /// The run folder (`runs/<id>`).
    pub dir: PathBuf,
    /// Its commands: step name and the `mosyn` arguments.
    pub commands: Vec<(&'static str, Vec<String>)>,
}

impl RunJob {
    fn logs(&self) -> PathBuf {
        self.dir.with_extension("logs")
    }
}

/// What one task did.
#[derive(Debug, Clone)]
pub struct TaskInfo {
    pub run: String,
    /// `<job>_<index>`, or empty for a run never submitted.
    pub task: String,
    pub node: String,
    /// Slurm's state (`COMPLETED`, `FAILED`, `CANCELLED`, `TIMEOUT`, ...), or `PENDING` / `RUNNING`.
    pub state: String,
    /// The task's wall time: its commands' seconds added up.
    pub seconds: f64,
    /// Each command: step, seconds, exit status.
    pub commands: Vec<(String, f64, i32)>,
}

/// `s` quoted for bash.
fn sh(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// FNV-1a of `text`, as 16 hex digits.
fn checksum(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// The script of one run: every command in turn, timed, stopping at the first that fails, then `done` with
/// the checksum of what came before. Training resumes from the run's checkpoint when one is there (a task cut
/// off by `scancel` or the time limit).
fn run_script(bin: &Path, r: &RunJob) -> String {
    let body = run_body(bin, r);
    format!("{body}echo {} > \"$L/done\"\n", checksum(&body))
}

/// [`run_script`] without its last line.
fn run_body(bin: &Path, r: &RunJob) -> String {
    let (logs, dir) = (r.logs().display().to_string(), r.dir.display().to_string());
    let mut s = String::new();
    let _ = writeln!(s, "#!/usr/bin/env bash");
    let _ =
        writeln!(s, "# The commands of run {}, written by cargo xtask experiment --launcher slurm.", r.id);
    let _ = writeln!(s, "set -u");
    let _ = writeln!(s, "L={}\nRUN={}\nMOSYN={}", sh(&logs), sh(&dir), sh(&bin.display().to_string()));
    let _ = writeln!(s, "export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-1}}\"");
    let _ = writeln!(s, "mkdir -p \"$L\" && hostname > \"$L/node\" || exit 3");
    let _ = writeln!(
        s,
        "echo \"${{SLURM_ARRAY_JOB_ID:-${{SLURM_JOB_ID:-}}}}_${{SLURM_ARRAY_TASK_ID:-}}\" > \"$L/task\""
    );
    let _ = writeln!(s, "rm -f \"$L/done\" \"$L/commands.tsv\"");
    let _ = writeln!(s, "step() {{");
    let _ = writeln!(s, "  local name=$1; shift");
    let _ = writeln!(s, "  local t0=$EPOCHREALTIME");
    let _ = writeln!(s, "  \"$MOSYN\" \"$@\" > \"$L/$name.log\" 2>&1");
    let _ = writeln!(s, "  local rc=$?");
    let _ = writeln!(
        s,
        "  printf '%s\\t%s\\t%s\\n' \"$name\" \"$(awk -v a=\"$t0\" -v b=\"$EPOCHREALTIME\" 'BEGIN {{ printf \"%.2f\", b - a }}')\" \"$rc\" >> \"$L/commands.tsv\""
    );
    let _ = writeln!(s, "  [ \"$rc\" -eq 0 ] || exit \"$rc\"");
    let _ = writeln!(s, "}}");
    let _ = writeln!(
        s,
        "if [ -f \"$RUN/checkpoint/state.json\" ]; then RESUME=--resume; else rm -rf \"$RUN\"; RESUME=; fi"
    );
    for (step, args) in &r.commands {
        let quoted: Vec<String> = args.iter().map(|a| sh(a)).collect();
        let resume = if *step == "train" { " $RESUME" } else { "" };
        let _ = writeln!(s, "step {step} {}{resume}", quoted.join(" "));
    }
    s
}

/// True when `r` finished every command of the script this command line writes now.
fn complete(bin: &Path, r: &RunJob) -> bool {
    let want = checksum(&run_body(bin, r));
    std::fs::read_to_string(r.logs().join("done")).is_ok_and(|d| d.trim() == want)
}

/// Runs `cmd`; its stdout, or one line with its stderr.
fn output(cmd: &mut Command, what: &str) -> Result<String, String> {
    let o = cmd.output().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            format!(
                "no {what} on the PATH: --launcher slurm runs on a machine that can submit Slurm jobs (docs/cluster.md)"
            )
        } else {
            format!("{what}: {e}")
        }
    })?;
    if o.status.success() {
        Ok(String::from_utf8_lossy(&o.stdout).into_owned())
    } else {
        let err = String::from_utf8_lossy(&o.stderr);
        let line = err.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" / ");
        Err(if line.is_empty() { format!("{what} failed ({})", o.status) } else { line })
    }
}

/// The last submission for the experiment folder `out`, if any: its job id and the array indices it
/// submitted (`slurm.job`: the id on the first line, the indices on the second).
fn last_job(out: &Path) -> Option<(String, Vec<usize>)> {
    let text = std::fs::read_to_string(out.join("slurm.job")).ok()?;
    let mut lines = text.lines();
    let job = lines.next()?.trim().to_string();
    let indices = lines.next().unwrap_or("").split(',').filter_map(|i| i.trim().parse().ok()).collect();
    (!job.is_empty()).then_some((job, indices))
}

/// The job id of the last submission for `out`, if any.
pub fn last_job_id(out: &Path) -> Option<String> {
    last_job(out).map(|j| j.0)
}

/// The tasks of `job` that Slurm still holds: array index -> (state, node).
fn queued(job: &str) -> Result<BTreeMap<usize, (String, String)>, String> {
    let text = match output(Command::new("squeue").args(["-h", "-r", "-j", job, "-o", "%K|%T|%N"]), "squeue")
    {
        Ok(t) => t,
        // A job Slurm has forgotten (finished longer ago than its MinJobAge) is not in the queue.
        Err(e) if e.contains("Invalid job id") => String::new(),
        Err(e) => return Err(format!("squeue: {e}")),
    };
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let f: Vec<&str> = line.trim().split('|').collect();
        if let (Some(i), Some(state)) = (f.first().and_then(|i| i.parse().ok()), f.get(1)) {
            out.insert(i, (state.to_string(), f.get(2).unwrap_or(&"").to_string()));
        }
    }
    Ok(out)
}

/// The states of `job`'s tasks from accounting (index -> (state, node)), or `None` where the cluster keeps none.
fn accounted(job: &str) -> Option<BTreeMap<usize, (String, String)>> {
    let text = output(
        Command::new("sacct").args(["-n", "-P", "-X", "-j", job, "-o", "JobID,State,NodeList"]),
        "sacct",
    )
    .ok()?;
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let f: Vec<&str> = line.trim().split('|').collect();
        let Some(i) = f.first().and_then(|id| id.rsplit_once('_')).and_then(|(_, i)| i.parse().ok()) else {
            continue;
        };
        let state = f.get(1).and_then(|s| s.split_whitespace().next()).unwrap_or("UNKNOWN").to_string();
        out.insert(i, (state, f.get(2).unwrap_or(&"").to_string()));
    }
    (!out.is_empty()).then_some(out)
}

/// The array index of each run in the batch script (the grid's order).
fn index_of(runs: &[RunJob], id: &str) -> usize {
    runs.iter().position(|r| r.id == id).unwrap_or(0)
}

/// Writes the batch script and the run scripts, and submits the runs that are not complete as one job array;
/// returns the job id and how many runs it holds, or `None` when every run is complete.
pub fn submit(
    out: &Path,
    preset: &str,
    bin: &Path,
    runs: &[RunJob],
    s: &SlurmOptions,
) -> Result<Option<(String, usize)>, String> {
    if let Some((job, _)) = last_job(out) {
        let active = queued(&job)?;
        if !active.is_empty() {
            return Err(format!(
                "job {job} still has {} task(s) queued or running for {}: wait for it (cargo xtask experiment --report {}) or cancel it (scancel {job})",
                active.len(),
                out.display(),
                out.display()
            ));
        }
    }
    let todo: Vec<&RunJob> = runs.iter().filter(|r| !complete(bin, r)).collect();
    if todo.is_empty() {
        return Ok(None);
    }
    for r in runs {
        std::fs::create_dir_all(r.logs()).map_err(|e| format!("{}: {e}", r.logs().display()))?;
        let path = r.logs().join("run.sh");
        write_file(&path, run_script(bin, r))?;
    }
    let mut b = String::from("#!/usr/bin/env bash\n");
    let _ = writeln!(
        b,
        "# The {preset} experiment's grid, one array task per run; written by cargo xtask experiment."
    );
    let _ = writeln!(b, "#SBATCH --job-name=mosyn-{preset}");
    let _ = writeln!(b, "#SBATCH --output={}/runs/slurm-%A_%a.out", out.display());
    let _ = writeln!(b, "#SBATCH --ntasks=1");
    let _ = writeln!(b, "#SBATCH --cpus-per-task={}", s.cpus_per_task.unwrap_or(1));
    for (flag, v) in
        [("partition", &s.partition), ("time", &s.time), ("mem", &s.mem), ("account", &s.account)]
    {
        if let Some(v) = v {
            let _ = writeln!(b, "#SBATCH --{flag}={v}");
        }
    }
    for a in &s.sbatch_args {
        let _ = writeln!(b, "#SBATCH {a}");
    }
    let ids: Vec<String> = runs.iter().map(|r| sh(&r.id)).collect();
    let _ = writeln!(b, "RUNS=({})", ids.join(" "));
    let _ = writeln!(
        b,
        "exec bash {}/runs/\"${{RUNS[$SLURM_ARRAY_TASK_ID]}}\".logs/run.sh",
        sh(&out.display().to_string())
    );
    let script = out.join("experiment.sbatch");
    write_file(&script, b)?;
    let array: Vec<String> = todo.iter().map(|r| index_of(runs, &r.id).to_string()).collect();
    let text = output(
        Command::new("sbatch").arg("--parsable").arg(format!("--array={}", array.join(","))).arg(&script),
        "sbatch",
    )
    .map_err(|e| if e.starts_with("no sbatch") { e } else { format!("sbatch refused the job: {e}") })?;
    let job = text.trim().split(';').next().unwrap_or("").to_string();
    if job.is_empty() {
        return Err(format!("sbatch printed no job id for {}", script.display()));
    }
    let path = out.join("slurm.job");
    write_file(&path, format!("{job}\n{}\n", array.join(",")))?;
    Ok(Some((job, todo.len())))
}

/// Whether, and how, the task of `r` in `job` (index `i`) ended, from its files and its Slurm output.
fn ended_state(out: &Path, bin: &Path, r: &RunJob, job: &str, i: usize) -> String {
    if complete(bin, r) {
        return "COMPLETED".into();
    }
    let log =
        std::fs::read_to_string(out.join("runs").join(format!("slurm-{job}_{i}.out"))).unwrap_or_default();
    if log.contains("DUE TO TIME LIMIT") {
        "TIMEOUT".into()
    } else if log.contains("CANCELLED") {
        "CANCELLED".into()
    } else {
        "FAILED".into()
    }
}

/// What every run's latest task did, from the files in `out`, the queue and (where there is one) accounting.
pub fn collect(out: &Path, bin: &Path, runs: &[RunJob]) -> Result<Vec<TaskInfo>, String> {
    let (job, submitted) = match last_job(out) {
        Some((j, i)) => (Some(j), i),
        None => (None, Vec::new()),
    };
    let queue = match &job {
        Some(j) => queued(j)?,
        None => BTreeMap::new(),
    };
    let acct = job.as_deref().and_then(accounted);
    let mut infos = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        let read =
            |name: &str| std::fs::read_to_string(r.logs().join(name)).unwrap_or_default().trim().to_string();
        let commands: Vec<(String, f64, i32)> = read("commands.tsv")
            .lines()
            .filter_map(|l| {
                let f: Vec<&str> = l.split('\t').collect();
                Some((f.first()?.to_string(), f.get(1)?.parse().ok()?, f.get(2)?.parse().ok()?))
            })
            .collect();
        let mut info = TaskInfo {
            run: r.id.clone(),
            task: read("task"),
            node: read("node"),
            state: String::new(),
            seconds: commands.iter().map(|c| c.1).sum(),
            commands,
        };
        let in_job = submitted.contains(&i);
        if in_job && job.as_ref().is_none_or(|j| info.task != format!("{j}_{i}")) {
            // Submitted last time, but the task has not written its files (yet, or ever).
            (info.node, info.commands, info.seconds) = (String::new(), Vec::new(), 0.0);
            info.task = format!("{}_{i}", job.as_deref().unwrap_or(""));
        }
        if let Some((state, node)) = job.as_ref().and_then(|_| queue.get(&i)) {
            info.state = state.clone();
            if info.node.is_empty() {
                info.node = node.clone();
            }
            info.task = format!("{}_{i}", job.as_deref().unwrap_or(""));
        } else if let (true, Some((state, node))) = (in_job, acct.as_ref().and_then(|a| a.get(&i))) {
            info.state = if complete(bin, r) { "COMPLETED".into() } else { state.clone() };
            if info.node.is_empty() {
                info.node = node.clone();
            }
        } else if info.task.is_empty() {
            info.state = if complete(bin, r) { "COMPLETED".into() } else { "NOT RUN".into() };
        } else {
            let (j, idx) = info.task.rsplit_once('_').unwrap_or(("", ""));
            info.state = ended_state(out, bin, r, j, idx.parse().unwrap_or(i));
        }
        infos.push(info);
    }
    Ok(infos)
}

/// The counts a waiting launcher shows.
fn counts(infos: &[TaskInfo]) -> String {
    let n = |f: &dyn Fn(&str) -> bool| infos.iter().filter(|t| f(&t.state)).count();
    format!(
        "{} pending, {} running, {} done, {} failed",
        n(&|s| s == "PENDING" || s == "CONFIGURING"),
        n(&|s| s == "RUNNING" || s == "COMPLETING"),
        n(&|s| s == "COMPLETED"),
        n(&|s| !matches!(s, "PENDING" | "CONFIGURING" | "RUNNING" | "COMPLETING" | "COMPLETED" | "NOT RUN"))
    )
}

/// Polls the queue until no task of `job` is pending or running, printing the counts when they change;
/// returns what every run's task did.
pub fn wait(out: &Path, bin: &Path, runs: &[RunJob], job: &str) -> Result<Vec<TaskInfo>, String> {
    let poll = std::env::var("MOSYN_SLURM_POLL_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(10.0f64);
    let start = Instant::now();
    let mut shown = String::new();
    loop {
        let active = !queued(job)?.is_empty();
        let infos = collect(out, bin, runs)?;
        let line = counts(&infos);
        if line != shown {
            eprintln!("  slurm job {job}: {line} ({})", fmt_secs(start.elapsed().as_secs_f64()));
            shown = line;
        }
        if !active {
            return Ok(infos);
        }
        std::thread::sleep(Duration::from_secs_f64(poll.max(0.2)));
    }
}

/// Lines naming each task that did not complete, with its logs; one line for a task that left nothing in the
/// experiment folder (the nodes cannot write there).
pub fn failures(out: &Path, runs: &[RunJob], infos: &[TaskInfo]) -> Vec<String> {
    let mut lines = Vec::new();
    for (r, t) in runs.iter().zip(infos) {
        if t.state == "COMPLETED" || t.state == "NOT RUN" {
            continue;
        }
        let slurm_out =
            t.task.rsplit_once('_').map(|(j, i)| out.join("runs").join(format!("slurm-{j}_{i}.out")));
        if t.node.is_empty() && t.commands.is_empty() {
            lines.push(format!(
                "{} ({}) {} without writing to {}: the experiment folder must be on a filesystem the compute nodes can write (docs/cluster.md){}",
                t.run,
                if t.task.is_empty() { "not started" } else { &t.task },
                t.state,
                out.display(),
                slurm_out.filter(|p| p.is_file()).map_or(String::new(), |p| format!("; see {}", p.display()))
            ));
            continue;
        }
        // The log of the command that failed, or of the one running when the task was stopped.
        let failed = t.commands.iter().find(|c| c.2 != 0).map(|c| c.0.clone());
        let next = r.commands.iter().map(|c| c.0.to_string()).find(|s| !t.commands.iter().any(|c| &c.0 == s));
        let last = failed.or(next).map_or("run.sh".to_string(), |s| format!("{s}.log"));
        lines.push(format!(
            "{} ({} on {}) {}: see {}{}",
            t.run,
            t.task,
            if t.node.is_empty() { "?" } else { &t.node },
            t.state,
            r.logs().join(last).display(),
            slurm_out.map_or(String::new(), |p| format!(" and {}", p.display()))
        ));
    }
    lines
}

/// The `"slurm"` member of `experiment.json`: the job id and each run's task, node, state and wall time.
pub fn record(job: Option<&str>, infos: &[TaskInfo]) -> SlurmRecord {
    SlurmRecord {
        job_id: job.map(str::to_string),
        tasks: infos
            .iter()
            .map(|t| SlurmTask {
                run: t.run.clone(),
                task: t.task.clone(),
                node: t.node.clone(),
                state: t.state.clone(),
                seconds: (t.seconds * 100.0).round() / 100.0,
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arguments_are_quoted_for_bash() {
        assert_eq!(sh("--steps"), "--steps");
        assert_eq!(sh("/a b/c"), "'/a b/c'");
        assert_eq!(sh("it's"), "'it'\\''s'");
        assert_eq!(sh(""), "''");
    }

    #[test]
    fn a_task_is_named_with_the_log_of_its_failing_command_or_the_folder_it_could_not_write() {
        let r = RunJob {
            id: "storn-k3-s2".into(),
            dir: PathBuf::from("/x/runs/storn-k3-s2"),
            commands: vec![("train", vec![]), ("eval", vec![]), ("benchmark", vec![])],
        };
        let task = |node: &str, commands: Vec<(String, f64, i32)>, state: &str| TaskInfo {
            run: r.id.clone(),
            task: "12_5".into(),
            node: node.into(),
            state: state.into(),
            seconds: 0.0,
            commands,
        };
        let out = Path::new("/x");
        // Stopped while it ran its second command: that command's log.
        let t = task("n1", vec![("train".into(), 5.0, 0)], "TIMEOUT");
        let line = &failures(out, std::slice::from_ref(&r), &[t])[0];
        assert!(
            line.starts_with("storn-k3-s2 (12_5 on n1) TIMEOUT: see /x/runs/storn-k3-s2.logs/eval.log"),
            "{line}"
        );
        // A command that failed: its log.
        let t = task("n1", vec![("train".into(), 5.0, 0), ("eval".into(), 1.0, 2)], "FAILED");
        let line = &failures(out, std::slice::from_ref(&r), &[t])[0];
        assert!(line.contains("storn-k3-s2.logs/eval.log"), "{line}");
        // Nothing written: the folder is not shared with the node.
        let line = &failures(out, std::slice::from_ref(&r), &[task("", vec![], "FAILED")])[0];
        assert!(line.contains("must be on a filesystem the compute nodes can write"), "{line}");
        // Completed and never-run tasks are not failures.
        assert!(failures(out, std::slice::from_ref(&r), &[task("n1", vec![], "COMPLETED")]).is_empty());
    }

    #[test]
    fn a_run_script_resumes_training_and_stops_at_a_failure() {
        let r = RunJob {
            id: "vrnn-k1-s1".into(),
            dir: PathBuf::from("/x/runs/vrnn-k1-s1"),
            commands: vec![
                ("train", vec!["train".into(), "--out".into(), "/x/runs/vrnn-k1-s1".into()]),
                ("eval", vec!["eval".into(), "/x/runs/vrnn-k1-s1".into()]),
            ],
        };
        let s = run_script(Path::new("/bin/mosyn"), &r);
        assert!(s.contains("step train train --out /x/runs/vrnn-k1-s1 $RESUME\n"), "{s}");
        assert!(s.contains("step eval eval /x/runs/vrnn-k1-s1\n"), "{s}");
        assert!(s.contains("RAYON_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\""), "{s}");
        assert!(s.contains("exit \"$rc\""), "{s}");
    }
}
