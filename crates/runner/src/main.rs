//! The `servolab` command-line tool.
fn main() {
    println!("servolab: under construction");
}
