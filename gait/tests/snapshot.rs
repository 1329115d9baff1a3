//! The committed table is exactly what `biped-gait generate` writes.

use biped_gait::chain::Chain;
use biped_gait::library::{library, table_source};
use biped_model::Params;

#[test]
fn committed_table_is_what_the_generator_writes() {
    let chain = Chain::<f64>::new(&Params::RABBIT);
    let designs = library(&chain).expect("every gait of the library designs");
    let generated = table_source(&designs);
    let committed = include_str!("../generated/gait_table.rs");
    assert!(
        generated == committed,
        "gait/generated/gait_table.rs is stale: run \
         `cargo run --release -p biped-gait -- generate --out gait/generated/gait_table.rs`"
    );
}
