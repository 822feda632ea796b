//! macOS needs `-undefined dynamic_lookup` for an extension module that
//! does not link libpython (maturin adds it too; this covers `cargo build`).
fn main() {
    pyo3_build_config::add_extension_module_link_args();
}
