//! A run's output folder, written so that its files always come from one run.
//!
//! Each file is written under a hidden temporary name in the folder
//! (`.biped-sim.PID.NAME.partial`) and renamed into place only when the whole run has
//! succeeded. The renames go in a fixed order with the last file (the summary) as the
//! commit mark: first the old files are removed, the mark first, then the new ones are
//! renamed in, the mark last. At every instant the folder's visible files are therefore
//! one run's, and the mark is there only when all of them are. A failed run removes its
//! temporaries and leaves the previous run's files as they were; a killed one leaves
//! only hidden `.partial` files, which the next run into the folder removes. An advisory
//! lock (`flock` on `.biped-sim.lock`) keeps two runs from writing one folder at once.

use std::fmt;
use std::fs::{self, File, OpenOptions};
use std::io;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// Prefix of every file of ours in an output folder that is not a result.
const PREFIX: &str = ".biped-sim.";
/// Suffix of a temporary.
const PARTIAL: &str = ".partial";
/// The lock file's name.
const LOCK: &str = ".biped-sim.lock";

/// An I/O error with what was being done and to which path.
#[derive(Debug)]
pub struct PathError {
    /// What was being done, e.g. "creating".
    pub action: &'static str,
    /// The path it was done to.
    pub path: PathBuf,
    /// For a temporary: the result file it stands for.
    pub for_file: Option<PathBuf>,
    /// The error.
    pub source: io::Error,
}

impl PathError {
    /// An error of `action` on `path`.
    pub fn new(action: &'static str, path: &Path, source: io::Error) -> Self {
        PathError {
            action,
            path: path.to_path_buf(),
            for_file: None,
            source,
        }
    }
}

impl fmt::Display for PathError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.for_file {
            Some(file) => write!(
                f,
                "{} {} (temporary of {}): {}",
                self.action,
                self.path.display(),
                file.display(),
                self.source
            ),
            None => write!(
                f,
                "{} {}: {}",
                self.action,
                self.path.display(),
                self.source
            ),
        }
    }
}

impl std::error::Error for PathError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

/// A file being written: its temporary and its final name.
#[derive(Debug)]
struct Staged {
    name: &'static str,
    tmp: PathBuf,
}

/// An output folder, locked, with the files of the current run staged in it.
#[derive(Debug)]
pub struct OutputDir {
    dir: PathBuf,
    staged: Vec<Staged>,
    committed: bool,
    // Held for the folder's lock; closing it releases the lock.
    _lock: File,
}

impl OutputDir {
    /// Creates the folder if needed, takes its lock and removes temporaries that killed
    /// runs left behind.
    pub fn open(dir: &Path) -> Result<Self, PathError> {
        fs::create_dir_all(dir)
            .map_err(|e| PathError::new("creating the output folder", dir, e))?;
        let lock_path = dir.join(LOCK);
        let lock = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .map_err(|e| PathError::new("creating the lock file", &lock_path, e))?;
        // SAFETY: flock on a descriptor this function owns; it only takes an advisory lock.
        if unsafe { libc::flock(lock.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let e = io::Error::last_os_error();
            let e = if e.kind() == io::ErrorKind::WouldBlock {
                io::Error::other("another biped-sim run is writing this folder")
            } else {
                e
            };
            return Err(PathError::new("locking", &lock_path, e));
        }
        // Holding the lock, every temporary here is a dead run's.
        let entries =
            fs::read_dir(dir).map_err(|e| PathError::new("listing the output folder", dir, e))?;
        for entry in entries.flatten() {
            let name = entry.file_name();
            let name = name.to_string_lossy();
            if name.starts_with(PREFIX) && name.ends_with(PARTIAL) {
                let p = entry.path();
                fs::remove_file(&p)
                    .map_err(|e| PathError::new("removing the stale temporary", &p, e))?;
            }
        }
        Ok(OutputDir {
            dir: dir.to_path_buf(),
            staged: Vec::new(),
            committed: false,
            _lock: lock,
        })
    }

    /// The final path of `name` in the folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Creates the temporary standing for `name`; files are committed in the order they
    /// are created, the last one as the mark that the set is complete.
    pub fn create(&mut self, name: &'static str) -> Result<(File, PathBuf), PathError> {
        let tmp = self
            .dir
            .join(format!("{PREFIX}{}.{name}{PARTIAL}", std::process::id()));
        let file = File::create(&tmp).map_err(|e| PathError {
            for_file: Some(self.path(name)),
            ..PathError::new("creating", &tmp, e)
        })?;
        self.staged.push(Staged {
            name,
            tmp: tmp.clone(),
        });
        Ok((file, tmp))
    }

    /// Writes `name` whole.
    pub fn write(&mut self, name: &'static str, contents: &[u8]) -> Result<(), PathError> {
        let (mut file, tmp) = self.create(name)?;
        let err = |action, e| PathError {
            for_file: Some(self.path(name)),
            ..PathError::new(action, &tmp, e)
        };
        io::Write::write_all(&mut file, contents).map_err(|e| err("writing", e))?;
        file.sync_all().map_err(|e| err("syncing", e))
    }

    /// The steps of a commit, in order: the previous run's files removed (the mark, the
    /// last staged, first), then the new ones renamed in (the mark last). Stopped after
    /// any step, the folder's visible files are a part of one run, and whole where the
    /// mark is.
    fn commit_steps(&self) -> Vec<Step> {
        let old = self
            .staged
            .iter()
            .skip(1)
            .rev()
            .map(|s| Step::Remove(self.dir.join(s.name)));
        let new = self
            .staged
            .iter()
            .map(|s| Step::Rename(s.tmp.clone(), self.dir.join(s.name)));
        old.chain(new).collect()
    }

    /// Puts the staged files in place of the previous run's (see the module's docs for
    /// the order). The temporaries must have been written and synced.
    pub fn commit(mut self) -> Result<Vec<PathBuf>, PathError> {
        for step in self.commit_steps() {
            step.apply()?;
        }
        self.committed = true;
        // The renames reach the disk with the folder's own entry.
        if let Ok(d) = File::open(&self.dir) {
            let _ = d.sync_all();
        }
        Ok(self.staged.iter().map(|s| self.dir.join(s.name)).collect())
    }
}

/// One step of a commit.
#[derive(Debug)]
enum Step {
    /// Remove a previous run's file, if there is one.
    Remove(PathBuf),
    /// Rename a temporary to its final name.
    Rename(PathBuf, PathBuf),
}

impl Step {
    fn apply(&self) -> Result<(), PathError> {
        match self {
            Step::Remove(p) => match fs::remove_file(p) {
                Ok(()) => Ok(()),
                Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
                Err(e) => Err(PathError::new("removing the previous run's", p, e)),
            },
            Step::Rename(tmp, p) => fs::rename(tmp, p).map_err(|e| PathError {
                for_file: Some(p.clone()),
                ..PathError::new("renaming", tmp, e)
            }),
        }
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            // A failed run: its temporaries go, the previous run's files stay.
            for s in &self.staged {
                let _ = fs::remove_file(&s.tmp);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn folder(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("biped-output-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<_> = fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_commit_replaces_the_set_and_a_failure_keeps_it() {
        let d = folder("commit");
        let mut o = OutputDir::open(&d).unwrap();
        o.write("a.txt", b"run 1").unwrap();
        o.write("mark.txt", b"run 1").unwrap();
        o.commit().unwrap();
        assert_eq!(names(&d), [".biped-sim.lock", "a.txt", "mark.txt"]);

        // A run that fails after staging one file.
        let mut o = OutputDir::open(&d).unwrap();
        o.write("a.txt", b"run 2").unwrap();
        drop(o);
        assert_eq!(names(&d), [".biped-sim.lock", "a.txt", "mark.txt"]);
        assert_eq!(fs::read(d.join("a.txt")).unwrap(), b"run 1");

        let mut o = OutputDir::open(&d).unwrap();
        o.write("a.txt", b"run 3").unwrap();
        o.write("mark.txt", b"run 3").unwrap();
        o.commit().unwrap();
        assert_eq!(fs::read(d.join("a.txt")).unwrap(), b"run 3");
        assert_eq!(fs::read(d.join("mark.txt")).unwrap(), b"run 3");
        let _ = fs::remove_dir_all(d);
    }

    #[test]
    fn a_commit_stopped_after_any_step_leaves_one_runs_files() {
        let d = folder("steps");
        let visible = |d: &Path| -> Vec<(String, Vec<u8>)> {
            names(d)
                .into_iter()
                .filter(|n| !n.starts_with('.'))
                .map(|n| {
                    let b = fs::read(d.join(&n)).unwrap();
                    (n, b)
                })
                .collect()
        };
        let mut o = OutputDir::open(&d).unwrap();
        for name in ["trace.csv", "plot.svg", "summary.json"] {
            o.write(name, b"old").unwrap();
        }
        o.commit().unwrap();
        let mut o = OutputDir::open(&d).unwrap();
        for name in ["trace.csv", "plot.svg", "summary.json"] {
            o.write(name, b"new").unwrap();
        }
        let steps = o.commit_steps();
        assert_eq!(steps.len(), 5);
        // A SIGKILL can land between any two steps: look at the folder after each.
        for (k, step) in steps.iter().enumerate() {
            step.apply().unwrap();
            let v = visible(&d);
            let runs: Vec<_> = v.iter().map(|(_, b)| b.clone()).collect();
            assert!(
                runs.windows(2).all(|w| w[0] == w[1]),
                "mixed after step {k}: {v:?}"
            );
            if v.iter().any(|(n, _)| n == "summary.json") {
                assert_eq!(v.len(), 3, "a mark without the whole set after step {k}");
            }
        }
        assert_eq!(visible(&d).len(), 3);
        assert!(visible(&d).iter().all(|(_, b)| b == b"new"));
        o.committed = true;
        let _ = fs::remove_dir_all(d);
    }

    #[test]
    fn one_run_at_a_time_and_stale_temporaries_go() {
        let d = folder("lock");
        let o = OutputDir::open(&d).unwrap();
        let e = OutputDir::open(&d).unwrap_err();
        assert!(e.to_string().contains("another biped-sim run"), "{e}");
        drop(o);
        fs::write(d.join(".biped-sim.99999.trace.csv.partial"), b"half a row").unwrap();
        let _o = OutputDir::open(&d).unwrap();
        assert_eq!(names(&d), [".biped-sim.lock"]);
        let _ = fs::remove_dir_all(d);
    }

    #[test]
    fn errors_name_the_path_and_the_action() {
        let d = folder("errors");
        fs::create_dir_all(&d).unwrap();
        let file = d.join("not-a-folder");
        fs::write(&file, b"").unwrap();
        let e = OutputDir::open(&file.join("out")).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("creating the output folder "), "{msg}");
        assert!(msg.contains("not-a-folder/out"), "{msg}");
        let _ = fs::remove_dir_all(d);
    }
}
