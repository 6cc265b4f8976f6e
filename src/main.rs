fn main() {
    std::process::exit(hydra_batch::cli::main());
}
