//! The firmware's structure, checked on its source: module imports run one way (no
//! cycle), every public type name is defined once, the crate forbids `unsafe`, and the HAL
//! speaks the protocol's joint vocabulary instead of a copy of it.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

use biped_firmware::hal::{self, ActuatorError, ImuReading, JointCommand, JointReading};
use biped_firmware::protocol::{self, JointFlags, SendError};
use biped_firmware::sensors::Measurements;
use biped_firmware::{FaultReason, SensorError};

fn src_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// Every `.rs` file under `dir`, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in fs::read_dir(&d).expect("readable source directory") {
            let path = entry.expect("directory entry").path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// The top-level module a source file belongs to (`src/protocol/link.rs` -> `protocol`).
fn module_of(path: &Path) -> String {
    let rel = path.strip_prefix(src_dir()).expect("under src");
    let first = rel.components().next().expect("non-empty path");
    let name = first.as_os_str().to_string_lossy();
    name.trim_end_matches(".rs").to_string()
}

/// The file's code lines: comments (`//`, `///`, `//!`) dropped, so that doc links are
/// not taken for imports.
fn code_lines(text: &str) -> impl Iterator<Item = &str> {
    text.lines().filter_map(|line| {
        let code = match line.find("//") {
            Some(i) => &line[..i],
            None => line,
        };
        (!code.trim().is_empty()).then_some(code)
    })
}

/// The names after each `crate::` in a line: `crate::hal::Joint` -> `hal`,
/// `crate::{hal, fault}` -> `hal`, `fault`.
fn crate_paths(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + "crate::".len()..];
        let names: Vec<&str> = if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            group[..end].split(',').collect()
        } else {
            vec![rest]
        };
        for name in names {
            let ident: String = name
                .trim()
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !ident.is_empty() {
                out.push(ident);
            }
        }
    }
    out
}

/// Module -> the crate modules it refers to by `crate::` path.
fn module_graph() -> BTreeMap<String, BTreeSet<String>> {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for path in rust_files(&src_dir()) {
        let module = module_of(&path);
        if module == "lib" {
            continue;
        }
        let text = fs::read_to_string(&path).expect("readable source");
        let deps = graph.entry(module.clone()).or_default();
        for line in code_lines(&text) {
            for name in crate_paths(line) {
                assert!(
                    name.starts_with(|c: char| c.is_lowercase()),
                    "{}: `crate::{name}` goes through a crate-root re-export; name the module \
                     so that the dependency is visible",
                    path.display()
                );
                if name != module {
                    deps.insert(name);
                }
            }
        }
    }
    graph
}

/// A cycle in `graph`, if any, as the list of modules along it.
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(start) = path.iter().position(|n| n == node) {
            let mut cycle = path[start..].to_vec();
            cycle.push(node.to_string());
            return Some(cycle);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_string());
        for dep in graph.get(node).into_iter().flatten() {
            if let Some(cycle) = visit(dep, graph, path, done) {
                return Some(cycle);
            }
        }
        path.pop();
        done.insert(node.to_string());
        None
    }
    let mut done = BTreeSet::new();
    for node in graph.keys() {
        if let Some(cycle) = visit(node, graph, &mut Vec::new(), &mut done) {
            return Some(cycle);
        }
    }
    None
}

#[test]
fn module_imports_run_one_way() {
    let graph = module_graph();
    for (module, deps) in &graph {
        let deps: Vec<&str> = deps.iter().map(String::as_str).collect();
        println!("{module:>10} -> {}", deps.join(", "));
    }
    if let Some(cycle) = find_cycle(&graph) {
        panic!("module cycle: {}", cycle.join(" -> "));
    }
    // The vocabulary sits below the HAL, and each stage below its consumer.
    let forbidden = [
        ("fault", "hal"),
        ("hal", "controller"),
        ("hal", "robot"),
        ("sensors", "controller"),
        ("sensors", "estimator"),
        ("estimator", "controller"),
    ];
    for (from, to) in forbidden {
        assert!(
            !graph.get(from).is_some_and(|d| d.contains(to)),
            "{from} imports {to}"
        );
    }
}

#[test]
fn every_public_type_name_is_defined_once() {
    let mut seen: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for path in rust_files(&src_dir()) {
        let text = fs::read_to_string(&path).expect("readable source");
        let rel = path.strip_prefix(src_dir()).expect("under src").display();
        for line in code_lines(&text) {
            for keyword in ["pub struct ", "pub enum ", "pub trait ", "pub type "] {
                let Some(i) = line.find(keyword) else {
                    continue;
                };
                let name: String = line[i + keyword.len()..]
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                // Empty for a macro's `pub enum $name`: its invocations are counted.
                if !name.is_empty() {
                    seen.entry(name).or_default().push(rel.to_string());
                }
            }
        }
    }
    let duplicates: Vec<String> = seen
        .iter()
        .filter(|(_, files)| files.len() > 1)
        .map(|(name, files)| format!("{name} in {}", files.join(", ")))
        .collect();
    println!("{} public type names", seen.len());
    assert!(duplicates.is_empty(), "defined twice: {duplicates:?}");
}

#[test]
fn the_crate_forbids_unsafe_code() {
    let lib = fs::read_to_string(src_dir().join("lib.rs")).expect("lib.rs");
    assert!(
        code_lines(&lib).any(|l| l.trim() == "#![forbid(unsafe_code)]"),
        "lib.rs must `#![forbid(unsafe_code)]`"
    );
}

#[test]
fn the_hal_speaks_the_protocols_joint_and_flags() {
    // One joint type: the HAL's is the protocol's.
    let joint: protocol::Joint = hal::Joint::KneeLeft;
    assert_eq!(joint.index(), 2);
    assert_eq!(joint.number(), 3);
    assert!(!joint.is_hip());
    assert!(protocol::Joint::HipRight.is_hip());
    let hips: Vec<_> = hal::Joint::ALL.into_iter().filter(|j| j.is_hip()).collect();
    assert_eq!(hips, [protocol::Joint::HipLeft, protocol::Joint::HipRight]);

    // One flags type: a reading carries the protocol's `JointFlags`.
    let reading = JointReading {
        status: JointFlags {
            cmd_timeout: true,
            ..JointFlags::default()
        },
        ..JointReading::default()
    };
    assert!(reading.status.cmd_timeout);
    let m = Measurements {
        imu: ImuReading::default(),
        joints: [reading; 4],
    };
    assert!(m.joints.iter().all(|j| j.status.cmd_timeout));
    assert_eq!(JointCommand::DISABLED.torques.to_array(), [0.0; 4]);
}

#[test]
fn errors_name_only_what_a_hal_can_tell() {
    // The CAN HAL can tell a sensor that sent nothing usable, not which sensor a bus error
    // or a malformed frame belonged to: `NoSample` is the one sensor error.
    let describe = |e: SensorError| match e {
        SensorError::NoSample => "no sample",
    };
    assert_eq!(describe(SensorError::NoSample), "no sample");
    let reason = FaultReason::ImuUnavailable(SensorError::NoSample);
    assert_ne!(reason, FaultReason::ImuStale);

    // The link's refusals map one to one.
    assert_eq!(
        ActuatorError::from(SendError::QueueFull),
        ActuatorError::QueueFull
    );
    assert_eq!(
        ActuatorError::from(SendError::FrameRejected),
        ActuatorError::FrameRejected
    );
}
