//! Prints the layout of every touchplan sample type and service as markdown (the source of
//! `ipc/LAYOUT.md`), or with `--python` the Python ctypes module
//! (`examples/python/touchplan_types.py`).
fn main() {
    match std::env::args().nth(1).as_deref() {
        None => print!("{}", touchplan_ipc::layout::render_markdown()),
        Some("--python") => print!("{}", touchplan_ipc::python::render()),
        Some(other) => {
            eprintln!(
                "touchplan-ipc-layout: unknown argument {other:?}; usage: touchplan-ipc-layout [--python]"
            );
            std::process::exit(2);
        }
    }
}
