//! Builds the C shim over the native AprilTag 3 library (Debian's
//! libapriltag-dev, found with pkg-config; `make deps` installs it).

fn main() {
    println!("cargo:rerun-if-changed=csrc/apriltag_shim.c");
    let lib = match pkg_config::Config::new().atleast_version("3").probe("apriltag") {
        Ok(lib) => lib,
        Err(e) => {
            println!("cargo:warning=libapriltag-dev not found ({e}); run `make deps`");
            std::process::exit(1);
        }
    };
    let mut build = cc::Build::new();
    build.file("csrc/apriltag_shim.c").warnings(true);
    for p in &lib.include_paths {
        build.include(p);
    }
    build.compile("codewheel_apriltag_shim");
}
