//! Puts the board's memory map where cortex-m-rt's `link.x` looks for it (`memory.x` in
//! OUT_DIR): `memory-an386.x` (mps2-an386 and mps2-an500) for thumbv7em, `memory-an505.x`
//! (mps2-an505, secure aliases) for thumbv8m.main. No file of the package root may be
//! called `memory.x`: the linker looks in its working directory (the package root) first. On the AN505 build it sets `cfg(board_an505)`,
//! which selects that board's SysTick clock in the harness.

use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    let target = env::var("TARGET").unwrap_or_default();
    let an505 = target.starts_with("thumbv8m");
    let map = if an505 {
        "memory-an505.x"
    } else {
        "memory-an386.x"
    };
    fs::copy(map, out.join("memory.x")).expect("copy the memory map");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rustc-check-cfg=cfg(board_an505)");
    if an505 {
        println!("cargo:rustc-cfg=board_an505");
    }
    println!("cargo:rerun-if-changed=memory-an386.x");
    println!("cargo:rerun-if-changed=memory-an505.x");
    println!("cargo:rerun-if-changed=build.rs");
}
