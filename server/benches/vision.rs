//! Criterion bench of ArUco tracking on 1280×720 rendered frames of four moving robots:
//! full-frame detection with OpenCV's defaults vs the tracker (search windows; a tile sweep
//! only while a configured marker is missing). The same frames as `convoy bench vision`;
//! accuracy is asserted once up front.

// The harness of `convoy bench vision`, compiled into this bench as well (it lives on the
// binary's side, out of the library); only its accuracy check is used here.
#[path = "../src/cli/bench/vision.rs"]
#[allow(dead_code)]
mod vision_bench;

use convoy::sim::camera::{
    SimCamera, SimCameraConfig, StaticTruth, moving_robot_poses, render_moving_frames,
};
use convoy::vision::{CameraModel, DetectorTuning, MarkerDetector, Tracker, TrackerConfig};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::sync::Arc;
use vision_bench::run_vision_bench;

fn vision(c: &mut Criterion) {
    let report = run_vision_bench(60).expect("benchmark frames render and track");
    assert!(report.position_error_m_max <= 0.01, "{report:?}");
    assert!(report.heading_error_deg_max <= 2.0, "{report:?}");

    let model = CameraModel::default();
    let frames = render_moving_frames(300, model).expect("frames render");
    let mut group = c.benchmark_group("vision_1280x720_4_robots");
    let mut reference =
        MarkerDetector::new(Default::default(), DetectorTuning::OpenCvDefaults).expect("detector");
    let mut k = 0;
    group.bench_function("full_frame_opencv_defaults", |b| {
        b.iter(|| {
            let (frame, _) = &frames[k % frames.len()];
            k += 1;
            let found = reference.detect(frame, None).expect("detect");
            assert_eq!(found.len(), 4);
            black_box(found)
        })
    });
    let mut tuned =
        MarkerDetector::new(Default::default(), DetectorTuning::Tracking).expect("detector");
    let mut k = 0;
    group.bench_function("full_frame_tuned", |b| {
        b.iter(|| {
            let (frame, _) = &frames[k % frames.len()];
            k += 1;
            let found = tuned.detect(frame, None).expect("detect");
            assert_eq!(found.len(), 4);
            black_box(found)
        })
    });
    // A fifth configured robot that is not in view: the sweep runs on every frame.
    let mut absent = TrackerConfig::default();
    absent.markers.push(convoy::vision::MarkerAssignment {
        marker_id: 4,
        robot_id: 5,
    });
    for (name, config) in [
        ("tracked", TrackerConfig::default()),
        ("tracked_one_configured_robot_absent", absent),
    ] {
        let mut tracker = Tracker::new(config, model).expect("tracker");
        let mut k = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                let (frame, _) = &frames[k % frames.len()];
                k += 1;
                black_box(tracker.process(frame).expect("track"))
            })
        });
    }
    let config = SimCameraConfig {
        paced: false,
        ..SimCameraConfig::default()
    };
    let mut camera = SimCamera::new(config, Arc::new(StaticTruth::default())).expect("camera");
    let mut k = 0;
    group.bench_function("sim_camera_render", |b| {
        b.iter(|| {
            k += 1;
            black_box(camera.render(&moving_robot_poses(k)).expect("render"))
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).without_plots();
    targets = vision
}
criterion_main!(benches);
