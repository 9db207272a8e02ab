//! Prints the layout of every touchplan sample type as markdown (the source of `ipc/LAYOUT.md`).
fn main() {
    print!("{}", touchplan_ipc::layout::render_markdown());
}
