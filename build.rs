//! Builds the C shims: the one over the native AprilTag 3 library (Debian's
//! libapriltag-dev, found and linked with pkg-config) and the GStreamer
//! appsink reader (csrc/gst_shim.c), which is compiled against GStreamer's
//! headers (libgstreamer1.0-dev, libgstreamer-plugins-base1.0-dev) but not
//! linked: it loads the libraries with dlopen when a pipeline is opened.
//! `make deps` installs all of them.

fn main() {
    apriltag();
    gstreamer();
}

fn apriltag() {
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

fn gstreamer() {
    println!("cargo:rerun-if-changed=csrc/gst_shim.c");
    let mut build = cc::Build::new();
    build.file("csrc/gst_shim.c").warnings(true);
    for name in ["gstreamer-1.0", "gstreamer-app-1.0", "gstreamer-video-1.0"] {
        // Headers only: no link line, the shim finds the functions with dlsym.
        let lib = match pkg_config::Config::new().cargo_metadata(false).probe(name) {
            Ok(lib) => lib,
            Err(e) => {
                println!("cargo:warning={name} headers not found ({e}); run `make deps`");
                std::process::exit(1);
            }
        };
        for p in &lib.include_paths {
            build.include(p);
        }
        for (k, v) in &lib.defines {
            build.define(k, v.as_deref());
        }
    }
    build.compile("codewheel_gst_shim");
}
