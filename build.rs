//! Builds the C shims: the one over the native AprilTag 3 library (Debian's
//! libapriltag-dev, found with pkg-config and linked), and the two over
//! FFmpeg's C API (csrc/av_shim.c) and GStreamer's appsink
//! (csrc/gst_shim.c), compiled against their headers only: they load the
//! libraries with dlopen when a video or a pipeline is first opened, so
//! commands that read neither never load them. `make deps` installs every
//! package.

fn main() {
    apriltag();
    ffmpeg();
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

fn ffmpeg() {
    println!("cargo:rerun-if-changed=csrc/av_shim.c");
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
