//! Where a video's frames spend their time: the pipeline's stages
//! (detection, pose, wheels) per frame, median and mean, and the decoder's
//! frames alone, for one thread count.
//!
//! ```sh
//! cargo run --release --example stage_times -- VIDEO RIG CALIB [THREADS]
//! ```

use codewheel::camera::Camera;
use codewheel::pipeline::{Pipeline, PipelineConfig, ReaderOptions, Stage};
use codewheel::rig::Rig;
use codewheel::source::{DeviceRequest, Input, Source};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (video, rig, calib) = match args.as_slice() {
        [v, r, c, ..] => (v, r, c),
        _ => {
            eprintln!("usage: stage_times VIDEO RIG CALIB [THREADS]");
            std::process::exit(2);
        }
    };
    let threads = args.get(3).map_or(Ok(0), |t| t.parse())?;
    let input = Input::resolve(video)?;
    let t = Instant::now();
    let frames: Vec<_> =
        Source::open(&input, 30.0, DeviceRequest::default())?.filter_map(|f| Some((f.index, f.time_s, f.image.ok()?))).collect();
    let decode = t.elapsed();
    // `read`'s defaults for a video: the motion reader, tags followed.
    let config = PipelineConfig { threads, reader: ReaderOptions::parse("motion")?, ..PipelineConfig::default() };
    let mut pipeline = Pipeline::new(Camera::load(calib)?, Rig::load(rig)?, config)?;
    let times: Arc<Mutex<Vec<(Stage, Duration)>>> = Arc::default();
    let sink = Arc::clone(&times);
    pipeline.set_timing(Some(Box::new(move |stage, d| sink.lock().unwrap().push((stage, d)))));
    let mut per_frame = Vec::new();
    for (index, time_s, image) in &frames {
        let t = Instant::now();
        pipeline.process(*index, *time_s, image)?;
        per_frame.push(t.elapsed());
    }
    let n = frames.len().max(1) as f64;
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    println!("{} frames; decoding alone {:.2} ms a frame", frames.len(), ms(decode) / n);
    let summary = |name: &str, mut v: Vec<Duration>| {
        v.sort();
        let total: Duration = v.iter().sum();
        println!("{name:>8}: median {:.2} ms, mean {:.2} ms a frame", v.get(v.len() / 2).map_or(0.0, |d| ms(*d)), ms(total) / n);
    };
    let times = times.lock().unwrap();
    for stage in [Stage::Detect, Stage::Pose, Stage::Wheel] {
        summary(&format!("{stage:?}"), times.iter().filter(|(s, _)| *s == stage).map(|(_, d)| *d).collect());
    }
    summary("frame", per_frame);
    Ok(())
}
