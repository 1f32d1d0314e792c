//! gonio-sim: the simulated gonioreflectometer (filled in by the simulator work).
fn main() {
    eprintln!("gonio-sim: not built yet");
    std::process::exit(1);
}
