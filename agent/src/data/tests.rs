//! Tests of the dataset layer: round trips, atomic writes, precise errors on
//! corrupted data, and collection against the real spurious environments.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, Int64Array, RecordBatch};
use arrow_ipc::reader::FileReader;
use arrow_ipc::writer::FileWriter;
use arrow_schema::{Field, Schema};
use ibc_envs::{BoxSpace, EnvSpec, Pcg64, ResetOptions, Space, Task, make};
use serde_json::{Value, json};

use super::store::write_dataset;
use super::*;

/// A fresh folder under the system temp dir, removed on drop.
struct TempRoot(PathBuf);

impl TempRoot {
    fn new(tag: &str) -> Self {
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("ibc-dataset-{tag}-{}-{n}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).expect("temp dir");
        Self(dir)
    }
    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempRoot {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

/// A random policy over `space`, seeded.
fn random_policy(space: Space, seed: u64) -> impl FnMut(&[f32]) -> PolicyAction {
    let mut rng = Pcg64::from_seed(seed);
    move |_| match &space {
        Space::Discrete(d) => PolicyAction::Discrete(d.sample(&mut rng)),
        Space::Box(b) => PolicyAction::Continuous(b.sample(&mut rng)),
    }
}

fn collect_random(task: Task, episodes: usize, env_indices: &[u32], limit: u32) -> (CollectConfig, Vec<Dataset>) {
    let mut config = CollectConfig::new(task, "random", episodes);
    config.base_seed = 1000;
    config.env_indices = env_indices.to_vec();
    config.env.max_episode_steps = Some(limit);
    let space = make(&config.env).expect("env").action_space().clone();
    let datasets = collect(&config, &mut random_policy(space, 7)).expect("collect");
    (config, datasets)
}

/// A small dataset with continuous actions and awkward floats.
fn continuous_dataset() -> Dataset {
    let obs_space = BoxSpace::new(vec![f32::NEG_INFINITY, -1.0], vec![f32::INFINITY, 1.0]);
    let act_space = Space::Box(BoxSpace::new(vec![-1.0, -1.0], vec![1.0, 1.0]));
    let odd = [-0.0, f32::from_bits(1), f32::MAX, f32::NAN, 1e-30, -1.0];
    let ep = |id: u64, n: usize| {
        let obs: Vec<f32> = (0..(n + 1) * 2).map(|i| odd[i % odd.len()]).collect();
        let acts: Vec<f32> = (0..n * 2).map(|i| (i as f32 * 0.37).sin()).collect();
        let rewards: Vec<f64> = (0..n).map(|i| -(i as f64) * 0.1 + 1e-300).collect();
        let term: Vec<bool> = (0..n).map(|i| i + 1 == n).collect();
        Episode::new(
            id,
            (id == 0).then_some(u64::MAX),
            2,
            obs,
            Actions::Continuous { dim: 2, values: acts },
            rewards,
            term,
            vec![false; n],
        )
        .expect("episode")
        .with_metadata(Some(json!({"low": -0.1})), serde_json::Map::new())
    };
    let mut metadata = DatasetMetadata::new("tests/continuous-v3", obs_space, act_space);
    metadata.info.author = Some(vec!["a".into(), "b".into()]);
    metadata.info.ref_min_score = Some(-1.5);
    metadata.extra.insert("custom".into(), json!({"k": [1, 2]}));
    Dataset::new(metadata, vec![ep(0, 4), ep(1, 1), ep(2, 7)]).expect("dataset")
}

fn bits32(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn bits64(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Bitwise equality of two datasets (NaN and -0.0 included); the size is
/// only known after writing.
fn assert_same(a: &Dataset, b: &Dataset) {
    let (mut ma, mut mb) = (a.metadata().clone(), b.metadata().clone());
    ma.dataset_size = None;
    mb.dataset_size = None;
    assert_eq!(ma, mb);
    assert_eq!(a.episodes().len(), b.episodes().len());
    for (x, y) in a.episodes().iter().zip(b.episodes()) {
        assert_eq!((x.id(), x.seed(), x.len()), (y.id(), y.seed(), y.len()));
        assert_eq!(bits32(x.observations()), bits32(y.observations()));
        match (x.actions(), y.actions()) {
            (Actions::Continuous { dim: da, values: va }, Actions::Continuous { dim: db, values: vb }) => {
                assert_eq!(da, db);
                assert_eq!(bits32(va), bits32(vb));
            }
            (ax, ay) => assert_eq!(ax, ay),
        }
        assert_eq!(bits64(x.rewards()), bits64(y.rewards()));
        assert_eq!(x.terminations(), y.terminations());
        assert_eq!(x.truncations(), y.truncations());
        assert_eq!(x.options(), y.options());
        assert_eq!(x.extra(), y.extra());
    }
}

#[test]
fn round_trip_is_bitwise_identical() {
    let root = TempRoot::new("roundtrip");
    let (_, discrete) = collect_random(Task::Acrobot, 3, &[4], 40);
    for ds in [continuous_dataset(), discrete.into_iter().next().expect("one dataset")] {
        let dir = ds.write(root.path(), WriteOptions::default()).expect("write");
        assert_eq!(dir, root.path().join(ds.id()));
        let back = Dataset::read(root.path(), ds.id()).expect("read");
        assert_same(&ds, &back);
        assert!(back.metadata().dataset_size.is_some());
        // Reading the data folder directly gives the same.
        assert_same(&back, &Dataset::read_data_dir(&dir.join("data")).expect("read dir"));
    }
    // Minari's namespace metadata is in place for each level.
    assert!(root.path().join("tests/namespace_metadata.json").is_file());
    assert!(root.path().join("ibc_gym/namespace_metadata.json").is_file());
    assert!(root.path().join("ibc_gym/acrobot/namespace_metadata.json").is_file());
}

#[test]
fn refuses_to_overwrite_unless_asked() {
    let root = TempRoot::new("overwrite");
    let ds = continuous_dataset();
    ds.write(root.path(), WriteOptions::default()).expect("first write");
    let again = ds.write(root.path(), WriteOptions::default());
    assert!(matches!(again, Err(DatasetError::AlreadyExists { .. })), "{again:?}");
    let mut smaller = ds.clone();
    smaller.episodes.truncate(1);
    smaller
        .write(root.path(), WriteOptions { overwrite: true })
        .expect("overwrite");
    let back = Dataset::read(root.path(), ds.id()).expect("read");
    assert_eq!(back.total_episodes(), 1);
    assert_no_stray_entries(&root.path().join("tests"));
}

/// No hidden temporary folders left beside the datasets of a namespace.
fn assert_no_stray_entries(dir: &Path) {
    let names: Vec<String> = fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(names.is_empty(), "stray entries {names:?} in {}", dir.display());
}

#[test]
fn failed_write_leaves_no_dataset() {
    let ds = continuous_dataset();
    // 3 episodes x 2 files + the dataset metadata.
    for fail_at in [0usize, 3, 6] {
        let root = TempRoot::new("atomic");
        let mut written = 0;
        let mut hook = |_: &Path| {
            written += 1;
            if written > fail_at {
                Err(DatasetError::InvalidDataset("simulated failure".into()))
            } else {
                Ok(())
            }
        };
        let result = write_dataset(&ds, root.path(), WriteOptions::default(), &mut hook);
        assert!(matches!(result, Err(DatasetError::InvalidDataset(_))), "{result:?}");
        assert!(!root.path().join(ds.id()).exists());
        assert_no_stray_entries(&root.path().join("tests"));
        let read = Dataset::read(root.path(), ds.id());
        assert!(matches!(read, Err(DatasetError::MissingFile { .. })), "{read:?}");
    }
}

#[test]
fn panicking_write_leaves_no_dataset_and_keeps_the_old_one() {
    let root = TempRoot::new("panic");
    let ds = continuous_dataset();
    ds.write(root.path(), WriteOptions::default()).expect("first write");
    let mut changed = ds.clone();
    changed.episodes.truncate(2);
    let result = std::panic::catch_unwind(|| {
        let mut hook = |p: &Path| -> Result<(), DatasetError> {
            if p.ends_with("1/metadata.json") {
                panic!("simulated crash");
            }
            Ok(())
        };
        write_dataset(&changed, root.path(), WriteOptions { overwrite: true }, &mut hook)
    });
    assert!(result.is_err());
    assert_no_stray_entries(&root.path().join("tests"));
    let back = Dataset::read(root.path(), ds.id()).expect("the old dataset is intact");
    assert_eq!(back.total_episodes(), 3);
}

/// Writes the continuous dataset into a fresh root; returns the root (keep
/// it alive) and the data folder.
fn written(tag: &str) -> (TempRoot, PathBuf) {
    let root = TempRoot::new(tag);
    let data = continuous_dataset()
        .write(root.path(), WriteOptions::default())
        .expect("write")
        .join("data");
    (root, data)
}

fn read_back(data: &Path) -> Result<Dataset, DatasetError> {
    Dataset::read_data_dir(data)
}

/// Edits a JSON file in place.
fn edit_json(path: &Path, edit: impl FnOnce(&mut Value)) {
    let mut v: Value = pyjson::from_str(&fs::read_to_string(path).expect("read")).expect("json");
    edit(&mut v);
    fs::write(path, pyjson::to_string(&v).expect("json")).expect("write");
}

/// Rewrites the Arrow file of episode `ep` with edited columns.
fn edit_columns(data: &Path, ep: u32, edit: impl FnOnce(&mut Vec<Field>, &mut Vec<ArrayRef>)) {
    let path = data.join(ep.to_string()).join("part-0.arrow");
    let mut reader = FileReader::try_new(fs::File::open(&path).expect("open"), None).expect("reader");
    let batch = reader.next().expect("a batch").expect("batch");
    let mut fields: Vec<Field> = batch.schema().fields().iter().map(|f| f.as_ref().clone()).collect();
    let mut columns = batch.columns().to_vec();
    edit(&mut fields, &mut columns);
    let batch = RecordBatch::try_new(Arc::new(Schema::new(fields)), columns).expect("batch");
    let mut writer = FileWriter::try_new(fs::File::create(&path).expect("create"), &batch.schema()).expect("writer");
    writer.write(&batch).expect("write");
    writer.finish().expect("finish");
}

/// Reads the continuous dataset back after setting one key of its metadata.
fn read_with_key(tag: &str, key: &str, value: Value) -> Result<Dataset, DatasetError> {
    let (_root, data) = written(tag);
    edit_json(&data.join("metadata.json"), |v| v[key] = value);
    read_back(&data)
}

/// Replaces column `idx` of episode `ep` by zeros of type int64.
fn int64_column(data: &Path, ep: u32, idx: usize, name: &str) {
    edit_columns(data, ep, |fields, cols| {
        let n = cols[idx].len();
        fields[idx] = Field::new(name, arrow_schema::DataType::Int64, true);
        cols[idx] = Arc::new(Int64Array::from(vec![0i64; n]));
    });
}

#[test]
fn corrupted_json_is_reported_as_bad_json() {
    let (_root, data) = written("json");
    let meta = data.join("metadata.json");
    let text = fs::read_to_string(&meta).expect("read");
    fs::write(&meta, &text[..text.len() / 2]).expect("cut");
    let err = read_back(&data);
    assert!(
        matches!(&err, Err(DatasetError::BadJson { path, .. }) if *path == meta),
        "{err:?}"
    );

    let (_root, data) = written("json-ep");
    fs::write(data.join("1/metadata.json"), "{\"id\": 1, \"total_steps\": }").expect("write");
    let err = read_back(&data);
    assert!(
        matches!(&err, Err(DatasetError::BadJson { path, .. }) if path.ends_with("1/metadata.json")),
        "{err:?}"
    );

    // A space string that is not JSON is named by its key.
    let err = read_with_key("json-space", "action_space", json!("{\"type\": \"Box\", "));
    assert!(
        matches!(&err, Err(DatasetError::BadJson { what, .. }) if what == "action_space"),
        "{err:?}"
    );
}

#[test]
fn missing_files_are_named() {
    let (_root, data) = written("missing");
    fs::remove_file(data.join("2/part-0.arrow")).expect("rm");
    let err = read_back(&data);
    assert!(
        matches!(&err, Err(DatasetError::MissingFile { path }) if path.ends_with("2/part-0.arrow")),
        "{err:?}"
    );
    fs::remove_dir_all(data.join("1")).expect("rm");
    let err = read_back(&data);
    assert!(
        matches!(&err, Err(DatasetError::MissingFile { path }) if path.ends_with("1/metadata.json")),
        "{err:?}"
    );
    fs::remove_file(data.join("metadata.json")).expect("rm");
    assert!(matches!(read_back(&data), Err(DatasetError::MissingFile { .. })));
}

#[test]
fn a_dataset_in_the_wrong_folder_is_named() {
    let root = TempRoot::new("moved");
    let ds = continuous_dataset();
    let dir = ds.write(root.path(), WriteOptions::default()).expect("write");
    fs::rename(&dir, root.path().join("tests/moved-v0")).expect("move");
    let err = Dataset::read(root.path(), "tests/moved-v0");
    assert!(matches!(err, Err(DatasetError::InvalidMetadata { .. })), "{err:?}");
    let (_root, data) = written("huge-steps");
    edit_json(&data.join("0/metadata.json"), |v| v["total_steps"] = json!(u64::MAX));
    let err = read_back(&data);
    assert!(matches!(err, Err(DatasetError::InvalidMetadata { .. })), "{err:?}");
}

#[test]
fn truncated_arrow_file_is_reported() {
    let (_root, data) = written("truncated");
    let file = data.join("0/part-0.arrow");
    let bytes = fs::read(&file).expect("read");
    for keep in [0, 7, bytes.len() / 2, bytes.len() - 1] {
        fs::write(&file, &bytes[..keep]).expect("cut");
        let err = read_back(&data);
        assert!(
            matches!(&err, Err(DatasetError::TruncatedArrowFile { path, len }) if *path == file && *len == keep as u64),
            "{keep}: {err:?}"
        );
    }
    // Garbage that ends like an Arrow file is still rejected, by Arrow.
    let mut garbage = vec![7u8; 64];
    garbage.extend_from_slice(b"ARROW1");
    fs::write(&file, garbage).expect("write");
    assert!(matches!(read_back(&data), Err(DatasetError::Arrow { .. })));
}

#[test]
fn wrong_or_missing_columns_are_reported() {
    let (_root, data) = written("coltype");
    int64_column(&data, 1, 2, "rewards");
    let err = read_back(&data);
    assert!(
        matches!(&err, Err(DatasetError::ColumnType { column: "rewards", found, .. }) if found == "Int64"),
        "{err:?}"
    );

    let (_root, data) = written("colmissing");
    edit_columns(&data, 0, |fields, cols| {
        fields.remove(4);
        cols.remove(4);
    });
    let err = read_back(&data);
    assert!(
        matches!(
            err,
            Err(DatasetError::MissingColumn {
                column: "truncations",
                ..
            })
        ),
        "{err:?}"
    );

    // Integer actions where the action space is a Box.
    let (_root, data) = written("colact");
    int64_column(&data, 0, 1, "actions");
    let err = read_back(&data);
    assert!(
        matches!(err, Err(DatasetError::ColumnType { column: "actions", .. })),
        "{err:?}"
    );

    // Observations of the wrong element type.
    let (_root, data) = written("colobs");
    int64_column(&data, 2, 0, "observations");
    let err = read_back(&data);
    assert!(
        matches!(
            err,
            Err(DatasetError::ColumnType {
                column: "observations",
                ..
            })
        ),
        "{err:?}"
    );
}

#[test]
fn row_count_mismatches_are_reported() {
    let (_root, data) = written("rows");
    edit_json(&data.join("2/metadata.json"), |v| v["total_steps"] = json!(8));
    let err = read_back(&data);
    assert!(
        matches!(
            err,
            Err(DatasetError::RowCount {
                column: "observations",
                expected: 9,
                found: 8,
                ..
            })
        ),
        "{err:?}"
    );

    let err = read_with_key("totals", "total_steps", json!(11));
    assert!(
        matches!(
            err,
            Err(DatasetError::TotalMismatch {
                key: "total_steps",
                metadata: 11,
                found: 12,
                ..
            })
        ),
        "{err:?}"
    );
}

#[test]
fn mismatched_spaces_are_reported() {
    let wide = BoxSpace::new(vec![-1.0; 3], vec![1.0; 3]);
    let err = read_with_key("obsspace", "observation_space", json!(space::box_to_json(&wide)));
    assert!(
        matches!(
            err,
            Err(DatasetError::ObservationWidth {
                expected: 3,
                found: 2,
                ..
            })
        ),
        "{err:?}"
    );

    let narrow = Space::Box(BoxSpace::new(vec![-0.5, -0.5], vec![0.5, 0.5]));
    let err = read_with_key("actspace", "action_space", json!(space::space_to_json(&narrow)));
    assert!(matches!(err, Err(DatasetError::ActionOutOfSpace { .. })), "{err:?}");

    let wide = Space::Box(BoxSpace::new(vec![-1.0; 3], vec![1.0; 3]));
    let err = read_with_key("actwidth", "action_space", json!(space::space_to_json(&wide)));
    assert!(
        matches!(
            err,
            Err(DatasetError::ActionWidth {
                expected: 3,
                found: 2,
                ..
            })
        ),
        "{err:?}"
    );

    let root = TempRoot::new("discrete");
    let (_, sets) = collect_random(Task::CartPole, 2, &[0], 20);
    let dir = sets[0].write(root.path(), WriteOptions::default()).expect("write");
    let one = Space::Discrete(ibc_envs::Discrete::new(1));
    edit_json(&dir.join("data/metadata.json"), |v| {
        v["action_space"] = json!(space::space_to_json(&one))
    });
    let err = Dataset::read(root.path(), sets[0].id());
    assert!(
        matches!(&err, Err(DatasetError::ActionOutOfSpace { action, .. }) if action == "1"),
        "{err:?}"
    );

    let err = read_with_key("format", "data_format", json!("hdf5"));
    assert!(
        matches!(&err, Err(DatasetError::UnsupportedDataFormat { found, .. }) if found == "hdf5"),
        "{err:?}"
    );

    let dict = json!(r#"{"type": "Dict", "subspaces": {}}"#);
    let err = read_with_key("dict", "observation_space", dict);
    assert!(matches!(err, Err(DatasetError::UnsupportedSpace(_))), "{err:?}");
}

#[test]
fn inconsistent_datasets_are_not_written() {
    let ds = continuous_dataset();
    let mut bad_id = ds.clone();
    bad_id.metadata_mut().dataset_id = "no-version".into();
    let root = TempRoot::new("invalid");
    let err = bad_id.write(root.path(), WriteOptions::default());
    assert!(matches!(err, Err(DatasetError::InvalidDatasetId { .. })), "{err:?}");
    let mut bad_space = ds.clone();
    bad_space.metadata_mut().action_space = Space::Discrete(ibc_envs::Discrete::new(2));
    let err = bad_space.write(root.path(), WriteOptions::default());
    assert!(matches!(err, Err(DatasetError::InvalidDataset(_))), "{err:?}");
    assert_eq!(fs::read_dir(root.path()).expect("dir").count(), 0);
    let err = Episode::new(
        0,
        None,
        2,
        vec![0.0; 5],
        Actions::Discrete(vec![1, 1]),
        vec![0.0; 2],
        vec![false; 2],
        vec![false; 2],
    );
    assert!(matches!(err, Err(DatasetError::InvalidDataset(_))), "{err:?}");
}

#[test]
fn dataset_ids_follow_minari_rules() {
    for ok in [
        "a-v0",
        "ibc_gym/cartpole/expert-e0-v0",
        "ns/name_x-v12",
        "D4RL/door/human-v2",
    ] {
        assert!(validate_dataset_id(ok).is_ok(), "{ok}");
    }
    for bad in [
        "a",
        "a-v",
        "a-vx",
        "ns//a-v0",
        "../a-v0",
        "n/a-v0",
        "ns/a b-v0",
        "/a-v0",
        "ns/-v0",
        "ns/a.b-v0",
    ] {
        assert!(
            matches!(validate_dataset_id(bad), Err(DatasetError::InvalidDatasetId { .. })),
            "{bad}"
        );
    }
    assert_eq!(
        dataset_id(Task::CartPole, "expert", 0, 0),
        "ibc_gym/cartpole/expert-e0-v0"
    );
}

/// Steps the registry's spurious env with the recorded actions and checks
/// every observation, reward and flag of the dataset, bit for bit.
fn assert_replays(spec: &EnvSpec, ds: &Dataset) {
    let mut env = make(spec).expect("env");
    assert_eq!(env.observation_space(), &ds.metadata().observation_space);
    for ep in ds.episodes() {
        let (obs, _) = env
            .reset(Some(ep.seed().expect("seeded")), &ResetOptions::default())
            .expect("reset");
        assert_eq!(bits32(obs), bits32(ep.observation(0).expect("row 0")));
        for t in 0..ep.len() {
            let step = env.step(ep.actions().get(t).expect("action")).expect("step");
            assert_eq!(
                bits32(step.obs),
                bits32(ep.observation(t + 1).expect("row")),
                "step {t}"
            );
            assert_eq!(step.reward.to_bits(), ep.rewards()[t].to_bits());
            assert_eq!(step.terminated, ep.terminations()[t]);
            assert_eq!(step.truncated, ep.truncations()[t]);
        }
    }
}

#[test]
fn collection_equals_stepping_the_spurious_env() {
    for task in Task::ALL {
        let (config, datasets) = collect_random(task, 4, &[0, 1, 3], 60);
        assert_eq!(datasets.len(), 3);
        for (ds, &e) in datasets.iter().zip(&config.env_indices) {
            assert_eq!(ds.id(), config.dataset_id(e));
            assert_eq!(ds.total_episodes(), 4);
            let seeds: Vec<Option<u64>> = ds.episodes().iter().map(Episode::seed).collect();
            assert_eq!(seeds, vec![Some(1000), Some(1001), Some(1002), Some(1003)]);
            assert_replays(&config.env.clone().with_env_index(e), ds);
            let stored = collect::stored_injection(ds).expect("stored").expect("parses");
            assert_eq!(stored.env_index, e);
            let gym = ds.metadata().env_spec.as_ref().expect("env spec");
            assert_eq!(
                gym.to_env_spec().expect("ibc spec"),
                config.env.clone().with_env_index(e)
            );
        }
        // Same raw trajectories: the true dims, actions and rewards agree;
        // the spurious dims differ.
        let n = make(&config.env).expect("env").observation_space().dim();
        let (a, b) = (&datasets[0].episodes()[2], &datasets[1].episodes()[2]);
        let dim = a.obs_dim();
        let true_dims =
            |ep: &Episode| -> Vec<u32> { ep.observations().chunks(dim).flat_map(|r| bits32(&r[..n])).collect() };
        assert_eq!(true_dims(a), true_dims(b));
        assert_eq!(a.actions(), b.actions());
        assert_eq!(bits64(a.rewards()), bits64(b.rewards()));
        assert_ne!(a.observation(1).expect("row")[n..], b.observation(1).expect("row")[n..]);
    }
}

#[test]
fn collection_with_a_custom_injection_replays() {
    let mut config = CollectConfig::new(Task::CartPole, "custom", 2);
    config.env.spurious.noise_std = 0.05;
    config.env.spurious.indicator = false;
    config.env.max_episode_steps = Some(30);
    config.env_indices = vec![2];
    let space = make(&config.env).expect("env").action_space().clone();
    let datasets = collect(&config, &mut random_policy(space, 3)).expect("collect");
    assert_eq!(datasets[0].obs_dim(), 7);
    assert_replays(&config.env.clone().with_env_index(2), &datasets[0]);
}

#[test]
fn collection_rejects_bad_requests_before_rolling_out() {
    let mut calls = 0;
    let mut policy = |_: &[f32]| {
        calls += 1;
        PolicyAction::Discrete(0)
    };
    let mut config = CollectConfig::new(Task::CartPole, "bad name", 1);
    assert!(matches!(
        collect(&config, &mut policy),
        Err(DatasetError::InvalidDatasetId { .. })
    ));
    config.name = "ok".into();
    config.env.spurious.num_spurious = 0;
    assert!(matches!(collect(&config, &mut policy), Err(DatasetError::Env(_))));
    config.env.spurious.num_spurious = 3;
    config.env.max_episode_steps = Some(0);
    assert!(matches!(
        collect(&config, &mut policy),
        Err(DatasetError::InvalidDataset(_))
    ));
    assert_eq!(calls, 0);
    // A policy of the wrong kind is named.
    config.env.max_episode_steps = None;
    let mut continuous = |_: &[f32]| PolicyAction::Continuous(vec![0.0]);
    assert!(matches!(
        collect(&config, &mut continuous),
        Err(DatasetError::InvalidDataset(_))
    ));
}

#[test]
fn collection_with_copycat_holds_the_previous_actions_and_replays() {
    for task in Task::ALL {
        let mut config = CollectConfig::new(task, "copycat", 3);
        config.base_seed = 40;
        config.env.max_episode_steps = Some(40);
        config.env.spurious.copycat = Some(ibc_envs::CopycatConfig {
            envs: Some(vec![0, 3]),
            fill: -1.0,
        });
        config.env_indices = vec![0, 1, 3];
        let space = make(&config.env).expect("env").action_space().clone();
        // (Datasets hold actions in the space only, so nothing is clipped.)
        let datasets = collect(&config, &mut random_policy(space.clone(), 5)).expect("collect");
        let n = task.obs_dim();
        let m = match &space {
            Space::Discrete(_) => 1,
            Space::Box(b) => b.dim(),
        };
        for (ds, &e) in datasets.iter().zip(&config.env_indices) {
            let spec = config.env.clone().with_env_index(e);
            assert_eq!(ds.obs_dim(), n + 3 + m + 1);
            assert_replays(&spec, ds);
            let stored = collect::stored_injection(ds).expect("stored").expect("parses");
            assert_eq!(stored, spec.injection().expect("injection").expect("some"));
            assert_eq!(stored.copycat_range(), n + 3..n + 3 + m);
            let gym = ds.metadata().env_spec.as_ref().expect("env spec");
            assert_eq!(gym.to_env_spec().expect("ibc spec"), spec);
            let copies = e != 1;
            for ep in ds.episodes() {
                assert_eq!(
                    &ep.observation(0).expect("row 0")[n + 3..n + 3 + m],
                    &vec![-1.0f32; m][..]
                );
                for t in 0..ep.len() {
                    let dims = &ep.observation(t + 1).expect("row")[n + 3..n + 3 + m];
                    let want: Vec<f32> = match ep.actions().get(t).expect("action") {
                        _ if !copies => vec![-1.0; m],
                        ibc_envs::Action::Discrete(a) => vec![a as f32],
                        ibc_envs::Action::Continuous(a) => a.to_vec(),
                    };
                    assert_eq!(dims, &want[..], "{task} env {e} step {t}");
                }
            }
        }
    }
}

#[test]
fn collection_with_copycat_and_no_spurious_dims() {
    let mut config = CollectConfig::new(Task::Acrobot, "copycat", 2);
    config.env.max_episode_steps = Some(20);
    config.env.spurious.num_spurious = 0;
    config.env.spurious.copycat = Some(ibc_envs::CopycatConfig::default());
    config.env_indices = vec![1, 2];
    let space = make(&config.env).expect("env").action_space().clone();
    let datasets = collect(&config, &mut random_policy(space, 1)).expect("collect");
    for (ds, &e) in datasets.iter().zip(&config.env_indices) {
        assert_eq!(ds.obs_dim(), 6 + 1 + 1);
        assert_replays(&config.env.clone().with_env_index(e), ds);
    }
}

/// The shipped CartPole expert as a collection policy.
fn cartpole_expert() -> impl FnMut(&[f32]) -> PolicyAction {
    let mut expert = crate::experts::shipped::load(Task::CartPole).expect("expert").policy();
    move |s| match crate::policy::Policy::act(&mut expert, s) {
        ibc_envs::Action::Discrete(a) => PolicyAction::Discrete(a),
        ibc_envs::Action::Continuous(v) => PolicyAction::Continuous(v.to_vec()),
    }
}

/// Collects 3 short CartPole expert episodes for environments 0, 1 and 3.
fn collect_expert(demos: DemoMode) -> (CollectConfig, Vec<Dataset>) {
    let mut config = CollectConfig::new(Task::CartPole, "expert", 3);
    config.base_seed = 500;
    config.env_indices = vec![0, 1, 3];
    config.env.max_episode_steps = Some(40);
    config.demos = demos;
    let datasets = collect(&config, &mut cartpole_expert()).expect("collect");
    (config, datasets)
}

/// The first 4 dims (CartPole's true state) of every row of `ds`.
fn true_rows(ds: &Dataset) -> Vec<Vec<u32>> {
    ds.episodes()
        .iter()
        .flat_map(|ep| ep.observations().chunks(ep.obs_dim()).map(|r| bits32(&r[..4])))
        .collect()
}

#[test]
fn demo_modes_parse_and_serialize_by_name() {
    for mode in DemoMode::ALL {
        assert_eq!(mode.name().parse::<DemoMode>(), Ok(mode));
        assert_eq!(serde_json::to_value(mode).expect("json"), json!(mode.name()));
    }
    assert!("bogus".parse::<DemoMode>().is_err());
    assert_eq!(DemoMode::default(), DemoMode::Shared);
    assert_eq!(CollectConfig::new(Task::CartPole, "x", 1).demos, DemoMode::Shared);
    assert!(DemoMode::Distinct.first_seed(u64::MAX, 2, 1).is_err());
}

#[test]
fn shared_demonstrations_are_one_plain_rollout_from_base_seed() {
    let (config, datasets) = collect_expert(DemoMode::Shared);
    let plain = rollout(&config.env, &mut cartpole_expert(), 3, 500).expect("rollout");
    let expected: Vec<Vec<u32>> = plain
        .iter()
        .flat_map(|ep| ep.observations().chunks(4).map(bits32))
        .collect();
    for ds in &datasets {
        assert_eq!(true_rows(ds), expected, "{}", ds.id());
        let seeds: Vec<Option<u64>> = ds.episodes().iter().map(Episode::seed).collect();
        assert_eq!(seeds, vec![Some(500), Some(501), Some(502)]);
        assert!(
            !ds.metadata().extra.contains_key(DEMOS_KEY),
            "shared datasets are as before"
        );
        assert_eq!(stored_demo_mode(ds).expect("mode"), DemoMode::Shared);
    }
}

#[test]
fn distinct_demonstrations_are_each_environments_own_rollout() {
    let (config, datasets) = collect_expert(DemoMode::Distinct);
    for (p, (ds, &e)) in datasets.iter().zip(&config.env_indices).enumerate() {
        // Position p resets episode i with seed 500 + 3 p + i.
        let first = 500 + 3 * p as u64;
        let plain = rollout(&config.env, &mut cartpole_expert(), 3, first).expect("rollout");
        let expected: Vec<Vec<u32>> = plain
            .iter()
            .flat_map(|ep| ep.observations().chunks(4).map(bits32))
            .collect();
        assert_eq!(true_rows(ds), expected, "{}", ds.id());
        let seeds: Vec<Option<u64>> = ds.episodes().iter().map(Episode::seed).collect();
        assert_eq!(seeds, vec![Some(first), Some(first + 1), Some(first + 2)]);
        assert_eq!(
            ds.metadata().extra[DEMOS_KEY],
            json!({"mode": "distinct", "position": p, "first_seed": first, "episodes": 3})
        );
        // Still exactly what env e observes from those seeds and actions.
        assert_replays(&config.env.clone().with_env_index(e), ds);
    }
    assert_ne!(true_rows(&datasets[0])[..], true_rows(&datasets[1])[..]);
    assert_ne!(
        datasets[0].episodes()[0].observation(0).expect("row")[..4],
        datasets[1].episodes()[0].observation(0).expect("row")[..4]
    );
    // Position 0 is the shared collection.
    let (_, shared) = collect_expert(DemoMode::Shared);
    assert_eq!(true_rows(&datasets[0]), true_rows(&shared[0]));
    // The record survives writing and reading.
    let root = TempRoot::new("distinct");
    datasets[1].write(root.path(), WriteOptions::default()).expect("write");
    let back = Dataset::read(root.path(), datasets[1].id()).expect("read");
    assert_eq!(stored_demo_mode(&back).expect("mode"), DemoMode::Distinct);
    assert_eq!(
        back.metadata().extra[DEMOS_KEY],
        datasets[1].metadata().extra[DEMOS_KEY]
    );
}

#[test]
fn demonstrations_know_the_trajectory_of_every_row() {
    use crate::data::Demonstrations;
    let (_, datasets) = collect_random(Task::CartPole, 3, &[0, 1], 40);
    let refs: Vec<&Dataset> = datasets.iter().collect();
    let demos = Demonstrations::from_datasets(&refs, Some(2)).unwrap();
    let ids = demos.trajectory_ids().unwrap().to_vec();
    // Two episodes per environment, numbered in table order, each one
    // contiguous run of rows as long as the episode.
    let mut runs: Vec<(u32, usize)> = Vec::new();
    for &id in &ids {
        match runs.last_mut() {
            Some((last, len)) if *last == id => *len += 1,
            _ => runs.push((id, 1)),
        }
    }
    assert_eq!(runs.iter().map(|r| r.0).collect::<Vec<_>>(), [0, 1, 2, 3]);
    let lengths: Vec<usize> = datasets
        .iter()
        .flat_map(|ds| ds.episodes()[..2].iter().map(|ep| ep.len()))
        .collect();
    assert_eq!(runs.iter().map(|r| r.1).collect::<Vec<_>>(), lengths);
    // Row selections and column selections keep them.
    let picked = demos.select_rows(&[3, 0, (demos.len() - 1) as u32]).unwrap();
    assert_eq!(picked.trajectory_ids().unwrap(), [ids[3], ids[0], 3]);
    assert_eq!(demos.select_dims(&[0]).unwrap().trajectory_ids().unwrap(), &ids[..]);
    // From parts: none until given, and then checked.
    let parts = Demonstrations::from_parts(1, 2, vec![0.0; 4], vec![0, 1, 0, 1], vec![0, 0, 1, 1]).unwrap();
    assert!(parts.trajectory_ids().is_none());
    assert!(parts.clone().with_trajectory_ids(vec![0, 0, 1]).is_err());
    let err = parts.clone().with_trajectory_ids(vec![0, 0, 0, 1]).unwrap_err();
    assert!(err.to_string().contains("environments 0 and 1"), "{err}");
    let given = parts.with_trajectory_ids(vec![5, 5, 9, 9]).unwrap();
    assert_eq!(given.trajectory_ids().unwrap(), [5, 5, 9, 9]);
}
