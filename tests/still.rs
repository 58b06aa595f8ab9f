//! Image files read as OpenCV reads them: every format the reader takes,
//! written by an outside encoder (ffmpeg), read through `Source` as a
//! directory of images, and compared with the grey OpenCV's `cvtColor`
//! and `convertTo` make of the same pixels.

mod common;

use codewheel::source::{DeviceRequest, Input, Source};
use image::GrayImage;
use opencv::core::{Mat, CV_16UC3, CV_8U, CV_8UC3};
use opencv::prelude::*;
use std::path::Path;
use std::process::Command;

const W: u32 = 96;
const H: u32 = 64;
/// A 16-bit picture whose samples are not the 8-bit ones times 257: the
/// test picture's levels scaled in 16 bits.
const DEEP: &str = "format=rgb48le,lutrgb=r='val*0.7':g='val*0.9+100':b='val*0.5+33'";

/// ffmpeg's colour test picture (testsrc2: colour bars, a ramp, text) as `out`.
fn ffmpeg(out: &Path, args: &[&str]) {
    let st = Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i"])
        .arg(format!("testsrc2=size={W}x{H}:rate=1"))
        .args(["-frames:v", "1"])
        .args(args)
        .arg(out)
        .status()
        .unwrap();
    assert!(st.success(), "ffmpeg could not write {}", out.display());
}

/// The grey OpenCV makes of RGB pixels (`cvtColor(RGB2GRAY)`).
fn opencv_grey(rgb: &image::RgbImage) -> GrayImage {
    let src = Mat::new_rows_cols_with_data(H as i32, (W * 3) as i32, rgb.as_raw()).unwrap();
    let src = src.reshape(3, H as i32).unwrap();
    assert_eq!(src.typ(), CV_8UC3);
    let mut grey = Mat::default();
    opencv::imgproc::cvt_color(&src, &mut grey, opencv::imgproc::COLOR_RGB2GRAY, 0).unwrap();
    GrayImage::from_raw(W, H, grey.data_bytes().unwrap().to_vec()).unwrap()
}

/// The grey OpenCV makes of 16-bit RGB pixels: `convertTo(CV_8U, 1/257)`, then `cvtColor`.
fn opencv_grey16(rgb: &image::ImageBuffer<image::Rgb<u16>, Vec<u16>>) -> GrayImage {
    let src = Mat::new_rows_cols_with_data(H as i32, (W * 3) as i32, rgb.as_raw()).unwrap();
    let src = src.reshape(3, H as i32).unwrap();
    assert_eq!(src.typ(), CV_16UC3);
    let mut eight = Mat::default();
    src.convert_to(&mut eight, CV_8U, 1.0 / 257.0, 0.0).unwrap();
    let rgb8 = image::RgbImage::from_raw(W, H, eight.data_bytes().unwrap().to_vec()).unwrap();
    opencv_grey(&rgb8)
}

fn worst(a: &GrayImage, b: &GrayImage) -> u8 {
    assert_eq!(a.dimensions(), b.dimensions());
    a.as_raw().iter().zip(b.as_raw()).map(|(x, y)| x.abs_diff(*y)).max().unwrap()
}

fn mean_diff(a: &GrayImage, b: &GrayImage) -> f64 {
    a.as_raw().iter().zip(b.as_raw()).map(|(x, y)| f64::from(x.abs_diff(*y))).sum::<f64>() / a.len() as f64
}

#[test]
fn every_image_format_reads_as_opencvs_grey() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The reference: lossless 8- and 16-bit RGB, read back with the image crate.
    ffmpeg(&d.join("ref8.png"), &["-pix_fmt", "rgb24"]);
    ffmpeg(&d.join("ref16.png"), &["-vf", DEEP, "-pix_fmt", "rgb48be"]);
    let rgb8 = image::open(d.join("ref8.png")).unwrap().to_rgb8();
    let rgb16 = image::open(d.join("ref16.png")).unwrap().to_rgb16();
    assert!(rgb8.pixels().any(|p| p[0] != p[1] || p[1] != p[2]), "a colour picture");
    let (want8, want16) = (opencv_grey(&rgb8), opencv_grey16(&rgb16));
    // Every format of the reader's list, by name: (file, ffmpeg's options,
    // the most a pixel may be off OpenCV's grey of the reference).
    let frames = d.join("frames");
    std::fs::create_dir(&frames).unwrap();
    let cases: &[(&str, &[&str], u8)] = &[
        ("a.png", &["-pix_fmt", "rgb24"], 0),
        ("b.png", &["-pix_fmt", "rgba"], 0),
        ("c.png", &["-vf", DEEP, "-pix_fmt", "rgb48be"], 0),
        ("d.bmp", &["-pix_fmt", "bgr24"], 0),
        ("e.tif", &["-pix_fmt", "rgb24"], 0),
        ("f.tiff", &["-vf", DEEP, "-pix_fmt", "rgb48le"], 0),
        ("g.ppm", &["-pix_fmt", "rgb24"], 0),
        ("h.webp", &["-c:v", "libwebp", "-lossless", "1", "-pix_fmt", "bgra"], 0),
        // Lossy: the codec's own error (and ffmpeg's chroma subsampling)
        // at the test picture's sharp edges and text; the mean stays small.
        ("i.jpg", &["-q:v", "2", "-pix_fmt", "yuvj444p"], 255),
        ("j.jpeg", &["-q:v", "2", "-pix_fmt", "yuvj420p"], 255),
        ("k.webp", &["-c:v", "libwebp", "-quality", "95"], 255),
    ];
    for (name, args, _) in cases {
        ffmpeg(&frames.join(name), args);
    }
    // A grey PGM: its own pixels, unchanged.
    let grey = GrayImage::from_fn(W, H, |x, y| image::Luma([(x * 2 + y) as u8]));
    grey.save(frames.join("l.pgm")).unwrap();
    let input = Input::resolve(frames.to_str().unwrap()).unwrap();
    let read: Vec<GrayImage> = Source::open(&input, 1.0, DeviceRequest::default()).unwrap().map(|f| f.image.unwrap()).collect();
    assert_eq!(read.len(), cases.len() + 1);
    for ((name, _, most), got) in cases.iter().zip(&read) {
        let want = if name.starts_with(['c', 'f']) { &want16 } else { &want8 };
        let (off, mean) = (worst(got, want), mean_diff(got, want));
        eprintln!("{name}: worst {off}, mean {mean:.3}");
        assert!(off <= *most && mean <= 3.0, "{name}: a pixel {off} levels off OpenCV's grey, {mean:.2} on average");
    }
    assert_eq!(read[cases.len()], grey);
    // The 16-bit reference scales as OpenCV scales it: not simply the high byte.
    assert!(rgb16.pixels().any(|p| p[0] >> 8 != ((u32::from(p[0]) + 128) / 257) as u16));
}

#[test]
fn colour_to_grey_matches_opencv_on_every_value() {
    // All 256 levels of each channel against the others at a few levels.
    let rgb = image::RgbImage::from_fn(W, H, |x, y| {
        let v = ((y * W + x) % 256) as u8;
        let k = ((y * W + x) / 256) as u8;
        image::Rgb([v, k.wrapping_mul(37), v.wrapping_add(k.wrapping_mul(91))])
    });
    let want = opencv_grey(&rgb);
    let ours = codewheel::source::still::to_grey(image::DynamicImage::ImageRgb8(rgb)).unwrap();
    assert_eq!(worst(&ours, &want), 0);
}

#[test]
fn a_file_that_is_no_image_is_an_error_frame_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("a.png");
    GrayImage::from_pixel(8, 8, image::Luma([90])).save(&good).unwrap();
    let bad = dir.path().join("b.png");
    std::fs::write(&bad, b"this is text").unwrap();
    let input = Input::Images(vec![good, bad.clone()]);
    let frames: Vec<_> = Source::open(&input, 1.0, DeviceRequest::default()).unwrap().collect();
    assert!(frames[0].image.is_ok());
    let e = frames[1].image.as_ref().err().unwrap().to_string();
    assert!(e.starts_with(&format!("{}: ", bad.display())) && e.contains("not an image"), "{e}");
}
