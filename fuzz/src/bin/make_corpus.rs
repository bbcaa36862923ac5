//! Writes the committed seed corpus, `fuzz/corpus/<target>/`, from inputs
//! b4c itself makes: synthetic frames through its own episode, run and
//! model writers, and synthetic MAT-files in the Brain4Cars layout. None of
//! it comes from the Brain4Cars data, whose license forbids copying it
//! here; seeds made from the real files go to the gitignored
//! `fuzz/corpus-local/` (see fuzz/README.md).
//!
//! `cargo run --manifest-path fuzz/Cargo.toml --bin make-corpus -- fuzz/corpus`

use std::io::Cursor;
use std::path::{Path, PathBuf};

use anticipator::episode::LANDMARK_COUNT;
use anticipator::model::io::{new_card, sha256_hex, weights_bytes};
use anticipator::model::{Model, ModelKind, Net, Shape};
use anticipator::setting::Setting;
use anticipator::{Episode, InsideFrame, LanePosition, Maneuver, OutsideFrame, Source};
use matrw::__private::IndexMap;
use matrw::{matfile, matvar, CellArray, MatVariable, MatlabType, NumericArray, Structure};
use sim::record::{write_run, EgoFrame, RunRecord};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let [flag, data, out] = args.as_slice() {
        if flag == "--local" {
            return local_seeds(Path::new(data), Path::new(out));
        }
    }
    let out = PathBuf::from(args.first().cloned().unwrap_or_else(|| "fuzz/corpus".into()));
    let put = |target: &str, name: &str, bytes: &[u8]| {
        let dir = out.join(target);
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        std::fs::write(dir.join(name), bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
    };

    let ep = synthetic_episode(40);
    let mut mcap = Cursor::new(Vec::new());
    anticipator::episode_mcap::write_episode_to(&mut mcap, &ep).expect("episode");
    put("episode_mcap", "synthetic-40-frames.mcap", mcap.get_ref());

    put("run_file", "synthetic-160-frames.mcap", &run_file(160));

    put("model", "tiny-fusion", &tiny_model(Setting::AllNewFeatures, 2));
    put("model", "tiny-lane", &tiny_model(Setting::Lane, 1));

    let tmp = std::env::temp_dir().join(format!("b4c-make-corpus-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).expect("temp dir");
    put("mat", "synthetic-event.mat", &mat_bytes(&tmp, "event", synthetic_event(), false));
    put("mat", "synthetic-event-compressed.mat", &mat_bytes(&tmp, "eventz", synthetic_event(), true));
    put("mat", "synthetic-features.mat", &mat_bytes(&tmp, "features", synthetic_features(), false));
    let _ = std::fs::remove_dir_all(&tmp);

    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for (target, dir) in [
        ("scenario_toml", "scenarios"),
        ("profile_toml", "scenarios/drivers"),
        ("suite_toml", "scenarios/suites"),
    ] {
        for entry in std::fs::read_dir(root.join(dir)).expect("scenarios") {
            let path = entry.expect("entry").path();
            if path.extension().is_some_and(|e| e == "toml") {
                let name = path.file_name().expect("name").to_string_lossy().into_owned();
                // Populations sit beside the profiles but are their own format.
                let target = if name.ends_with(".population.toml") { "population_toml" } else { target };
                put(target, &name, &std::fs::read(&path).expect("toml"));
            }
        }
    }
}

/// Frames with every field the episode format carries, some left unknown.
fn synthetic_episode(n: usize) -> Episode {
    let (inside, outside) = streams(n);
    Episode {
        id: "synthetic_1".into(),
        source: Source::Synthetic { scenario: "fuzz".into(), seed: 1 },
        maneuver: Maneuver::LChange,
        frame_rate_hz: 25.0,
        first_tracked_frame: 2,
        maneuver_start_frame: n - 5,
        inside,
        outside,
    }
}

fn streams(n: usize) -> (Vec<InsideFrame>, Vec<OutsideFrame>) {
    let inside = (0..n)
        .map(|i| {
            let t = i as f64;
            InsideFrame {
                face_box_px: (i % 7 != 0).then_some([100.0 + t, 80.0, 60.0, 60.0]),
                landmarks_px: if i % 5 == 0 { Vec::new() } else { (0..LANDMARK_COUNT).map(|k| [k as f64 + t, 2.0 * k as f64]).collect() },
                match_prev_px: (0..(i % 3)).map(|k| [k as f64, t]).collect(),
                match_next_px: Vec::new(),
                head_euler_rad: (i % 4 != 0).then_some([0.01 * t, -0.2, 0.05]),
                likelihood: (i % 6 != 0).then_some(0.5 + 0.01 * t),
            }
        })
        .collect();
    let outside = (0..n)
        .map(|i| OutsideFrame {
            speed_kmh: (i % 9 != 0).then_some(50.0 + i as f64),
            lane: Some(LanePosition { lane_no: 1, total_lanes: 2 }),
            intersection: Some(i > n / 2),
            junction_distance_m: (i % 2 == 0).then_some(120.0 - i as f64),
        })
        .collect();
    (inside, outside)
}

/// A run file as `b4c run` writes it: a drive and one cut episode.
fn run_file(n: usize) -> Vec<u8> {
    let (inside, outside) = streams(n);
    let drive = Episode {
        id: "sim1_fuzz_drive".into(),
        source: Source::Synthetic { scenario: "fuzz".into(), seed: 1 },
        maneuver: Maneuver::EndAction,
        frame_rate_hz: 1.0 / sim::scenario::STEP_S,
        first_tracked_frame: n - 1,
        maneuver_start_frame: n - 1,
        inside: inside.clone(),
        outside: outside.clone(),
    };
    let cut = sim::truth::labels::cut_episode("fuzz", 1, &inside, &outside, n - 2, Maneuver::RChange).expect("cut");
    let frames: Vec<EgoFrame> = (0..n).map(ego).collect();
    let path = std::env::temp_dir().join(format!("b4c-make-corpus-run-{}.mcap", std::process::id()));
    write_run(&path, &RunRecord {
        scenario_name: "fuzz",
        seed: 1,
        scenario_toml: "name = \"fuzz\"\n",
        profile_toml: "",
        sumo_version: "none",
        frames: &frames,
        drive: &drive,
        intentions: &[],
        ground_truth: &[],
        episodes: std::slice::from_ref(&cut),
        head_poses: &[],
        roads: vec![("e_0".into(), vec![[0.0, 0.0], [100.0, 0.0]])],
        car_length_m: 4.5,
        car_width_m: 1.8,
    })
    .expect("run file");
    let bytes = std::fs::read(&path).expect("run file");
    let _ = std::fs::remove_file(&path);
    bytes
}

fn ego(i: usize) -> EgoFrame {
    let x_m = i as f64;
    EgoFrame {
        time_s: i as f64 * sim::scenario::STEP_S,
        x_m,
        y_m: 0.0,
        heading_rad: 0.0,
        speed_ms: 25.0,
        yaw_rate: 0.0,
        steer_rad: 0.0,
        latitude: None,
        longitude: None,
        lane_id: "e_0".into(),
        lane_no: 1,
        total_lanes: 2,
        left_lane: true,
        right_lane: false,
        lateral_m: 0.0,
        junction_distance_m: None,
        intersection: false,
        target_speed_ms: 25.0,
        sumo_x_m: x_m,
        sumo_y_m: 0.0,
        coupling_error_m: 0.0,
        leader: None,
        left_leader: None,
        left_follower: None,
        right_leader: None,
        right_follower: None,
    }
}

/// Card JSON, a NUL, the weights: the layout `harness::split_model` reads.
fn tiny_model(setting: Setting, members: usize) -> Vec<u8> {
    let layout = setting.feature_layout();
    let (kind, shape) = if setting == Setting::AllNewFeatures {
        (ModelKind::FRnnEl, Shape { arch: anticipator::model::net::Arch::Fusion, input_dims: layout.dims(), outside_dims: 4, hidden: 2, fusion: 2, outputs: setting.output_count() })
    } else {
        (ModelKind::SRnn, Shape { arch: anticipator::model::net::Arch::Simple, input_dims: layout.dims(), outside_dims: 0, hidden: 2, fusion: 0, outputs: setting.output_count() })
    };
    let mut card = new_card(kind, setting, shape, 1);
    card.members = members;
    card.param_count = shape.param_count() * members;
    let nets = (0..members as u64).map(|k| Net::init(shape, k)).collect();
    let model = Model::new(card.clone(), nets).expect("model");
    let weights = weights_bytes(&model).expect("weights");
    card.weights_sha256 = sha256_hex(&weights);
    let mut out = serde_json::to_vec(&card).expect("card");
    out.push(0);
    out.extend_from_slice(&weights);
    out
}

/// A `param_new` struct as in `params/<maneuver>/<event>/new_param_*.mat`,
/// with made-up tracks.
fn synthetic_event() -> matrw::MatFile {
    // Column-major `rows x cols` doubles.
    let matrix = |rows: usize, values: Vec<f64>| {
        let cols = values.len() / rows;
        MatVariable::NumericArray(NumericArray::new(vec![rows, cols], MatlabType::F64(values), None).expect("matrix"))
    };
    let frame = |i: f64| {
        // `box` is a Rust keyword, so the struct is built field by field.
        let mut fields = IndexMap::new();
        fields.insert("box".to_string(), matrix(1, vec![100.0 + i, 80.0, 60.0, 60.0]));
        let klt = (0..LANDMARK_COUNT).flat_map(|k| [k as f64 + i, 2.0 * k as f64]).collect();
        fields.insert("klt_points".to_string(), matrix(2, klt));
        fields.insert("match_prev".to_string(), matrix(2, vec![1.0, 2.0, 3.0, 4.0]));
        fields.insert("Euler".to_string(), matrix(1, vec![0.1, -0.2, 0.05]));
        fields.insert("lkhood".to_string(), matrix(1, vec![0.9]));
        fields.insert("speed".to_string(), matrix(1, vec![42.0 + i]));
        MatVariable::Structure(Structure::new(fields))
    };
    let frames = MatVariable::from(vec![frame(0.0), frame(1.0), frame(2.0)]);
    matfile!(param_new: matvar!({
        frame_start: 1.0,
        frame_end: 3.0,
        laneInfo: "1,2,0",
        frame_data: frames,
    }))
}

/// A `data` cell of `dims x windows` matrices, as in `features/*.mat`.
fn synthetic_features() -> matrw::MatFile {
    let event = |windows: usize| {
        let values = (0..3 * windows).map(|v| v as f64 / 10.0).collect();
        MatVariable::NumericArray(NumericArray::new(vec![3, windows], MatlabType::F64(values), None).expect("matrix"))
    };
    let cell = CellArray::new(vec![1, 2], vec![event(2), event(4)]).expect("cell");
    matfile!(data: MatVariable::CellArray(cell))
}

fn mat_bytes(tmp: &Path, name: &str, file: matrw::MatFile, compress: bool) -> Vec<u8> {
    let path = tmp.join(format!("{name}.mat"));
    matrw::save_matfile_v7(path.to_str().expect("utf-8 temp path"), file, compress).expect("mat");
    std::fs::read(&path).expect("mat")
}

/// Seeds from the real data, for the gitignored `fuzz/corpus-local/`: a few
/// Brain4Cars events as episode files, and the shipped model (trained on
/// the data). Never for `fuzz/corpus/`.
fn local_seeds(data: &Path, out: &Path) {
    let (files, _) = anticipator::import::params_mat::list_params_files(&data.join("params")).expect("params");
    let dir = out.join("episode_mcap");
    std::fs::create_dir_all(&dir).expect("dir");
    let small = files.iter().filter(|f| std::fs::metadata(&f.path).is_ok_and(|m| m.len() < 60_000));
    for f in small.step_by(40).take(4) {
        let ep = anticipator::import::params_mat::read_params_file(f).expect("event");
        let mut mcap = Cursor::new(Vec::new());
        anticipator::episode_mcap::write_episode_to(&mut mcap, &ep).expect("episode");
        std::fs::write(dir.join(format!("{}.mcap", f.event_id)), mcap.get_ref()).expect("write");
    }
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../anticipator/models");
    let mut model = std::fs::read(models.join("f-rnn-el.json")).expect("card");
    model.push(0);
    model.extend(std::fs::read(models.join("f-rnn-el.safetensors")).expect("weights"));
    std::fs::create_dir_all(out.join("model")).expect("dir");
    std::fs::write(out.join("model/f-rnn-el"), model).expect("write");
}
