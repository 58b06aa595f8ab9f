//! Builds the C shims: the one over the native AprilTag 3 library (Debian's
//! libapriltag-dev, found with pkg-config and linked), and the one over
//! FFmpeg's C API (csrc/av_shim.c), compiled against FFmpeg's headers only:
//! it loads the libraries with dlopen when a video is first opened, so they
//! are not linked. `make deps` installs both sets of packages.

fn main() {
    println!("cargo:rerun-if-changed=csrc/apriltag_shim.c");
    println!("cargo:rerun-if-changed=csrc/av_shim.c");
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

    // FFmpeg's headers only (cflags): the libraries are loaded at run time.
    let mut av = cc::Build::new();
    av.file("csrc/av_shim.c").warnings(true).flag_if_supported("-std=gnu11");
    for name in ["libavformat", "libavcodec", "libavutil", "libswscale", "libavdevice"] {
        match pkg_config::Config::new().cargo_metadata(false).probe(name) {
            Ok(found) => {
                for p in &found.include_paths {
                    av.include(p);
                }
            }
            Err(e) => {
                println!("cargo:warning={name}'s headers not found ({e}); run `make deps` (Debian: {name}-dev)");
                std::process::exit(1);
            }
        }
    }
    av.compile("codewheel_av_shim");
    // dlopen and dlsym (in libc itself since glibc 2.34; libdl before).
    println!("cargo:rustc-link-lib=dl");
}
