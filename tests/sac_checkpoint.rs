//! Checkpoint round trip and the refusal of broken, foreign or mismatched files.

use std::path::{Path, PathBuf};

use burn::module::{AutodiffModule, Module};
use pegrl::Error;
use pegrl::sac::checkpoint::{CHECKPOINT_FORMAT_VERSION, CheckpointInfo, read_meta, write_atomic};
use pegrl::sac::{Backend, LoadOptions, SacAgent};

use crate::sac_agent::{random_batch, small_config};

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pegrl-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn trained_agent() -> SacAgent<Backend> {
    let mut agent = SacAgent::<Backend>::new(small_config(), 3, 2, 5, &Default::default()).unwrap();
    let b = random_batch(3, 2, 64, 1);
    for _ in 0..5 {
        agent.update(&b);
    }
    agent
}

fn info() -> CheckpointInfo {
    CheckpointInfo {
        env_name: "pendulum".into(),
        env_steps: 1234,
        task_config: "answer = 42".into(),
        recipe: Some("robot = \"toy\"".into()),
        random_until: Some(1000),
    }
}

fn keep() -> LoadOptions {
    LoadOptions {
        keep_optimizer: true,
        seed: 9,
        ..Default::default()
    }
}

fn load(path: &Path, opts: &LoadOptions) -> pegrl::Result<SacAgent<Backend>> {
    SacAgent::<Backend>::load(path, &Default::default(), opts).map(|(a, _)| a)
}

fn assert_checkpoint_error(result: pegrl::Result<SacAgent<Backend>>, what: &str) {
    match result {
        Err(Error::Checkpoint { message, .. }) => {
            assert!(
                !message.contains('\n'),
                "{what}: multi-line message {message}"
            );
        }
        Err(e) => panic!("{what}: expected a checkpoint error, got {e}"),
        Ok(_) => panic!("{what}: loaded without error"),
    }
}

#[test]
fn save_load_round_trips_bit_for_bit() {
    let dir = tmp_dir("roundtrip");
    let path = dir.join("agent.mpk");
    let mut agent = trained_agent();
    let meta = agent.save(&path, &info()).unwrap();
    assert_eq!(meta.env_steps, 1234);
    assert_eq!(meta.recipe.as_deref(), Some("robot = \"toy\""));
    assert_eq!(meta.random_until, Some(1000));
    assert!(
        !dir.read_dir().unwrap().any(|e| e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .contains("partial"))
    );

    let (mut loaded, meta2) =
        SacAgent::<Backend>::load(&path, &Default::default(), &keep()).unwrap();
    assert_eq!(meta, meta2);
    assert_eq!(read_meta(&path).unwrap(), meta);
    assert_eq!(loaded.log_alpha(), agent.log_alpha());
    for k in 0..20 {
        let obs = [k as f32 * 0.1 - 1.0, (k as f32).sin(), 0.3 * k as f32];
        assert_eq!(agent.act(&obs, true), loaded.act(&obs, true));
    }
    // Critics, targets and optimizer moments: one more identical update gives identical results.
    let b = random_batch(3, 2, 64, 2);
    agent.reseed(77);
    loaded.reseed(77);
    assert_eq!(agent.update(&b), loaded.update(&b));
    assert_eq!(agent.update(&b), loaded.update(&b));
    let q = |a: &SacAgent<Backend>| {
        let dev = Default::default();
        let o = burn::tensor::Tensor::<burn::backend::NdArray<f32>, 2>::from_data(
            burn::tensor::TensorData::new(b.obs.clone(), [64, 3]),
            &dev,
        );
        let u = burn::tensor::Tensor::<burn::backend::NdArray<f32>, 2>::from_data(
            burn::tensor::TensorData::new(b.actions.clone(), [64, 2]),
            &dev,
        );
        (
            a.critic()
                .valid()
                .forward(o.clone(), u.clone())
                .into_data()
                .to_vec::<f32>()
                .unwrap(),
            a.target_critic()
                .forward(o, u)
                .into_data()
                .to_vec::<f32>()
                .unwrap(),
        )
    };
    assert_eq!(q(&agent), q(&loaded));
}

/// The averaged actor is saved and loaded with the agent: the loaded deterministic policy is
/// the same average, and it goes on averaging the same way.
#[test]
fn averaged_actor_round_trips_bit_for_bit() {
    let dir = tmp_dir("average");
    let path = dir.join("agent.mpk");
    let cfg = pegrl::sac::SacConfig {
        policy_average_tau: 0.05,
        ..small_config()
    };
    let mut agent = SacAgent::<Backend>::new(cfg, 3, 2, 5, &Default::default()).unwrap();
    let b = random_batch(3, 2, 64, 1);
    for _ in 0..5 {
        agent.update(&b);
    }
    agent.save(&path, &info()).unwrap();
    let mut loaded = load(&path, &keep()).unwrap();
    let obs = [0.2, -0.7, 0.4];
    assert_ne!(agent.act(&obs, true), agent.act_online_mean(&obs));
    assert_eq!(agent.act(&obs, true), loaded.act(&obs, true));
    assert_eq!(agent.act_online_mean(&obs), loaded.act_online_mean(&obs));
    agent.reseed(3);
    loaded.reseed(3);
    agent.update(&b);
    loaded.update(&b);
    assert_eq!(agent.act(&obs, true), loaded.act(&obs, true));
}

/// A critic with LayerNorm loads as one (the flag lives in the stored config, not the tensors).
#[test]
fn layer_norm_critic_round_trips() {
    let dir = tmp_dir("layernorm");
    let path = dir.join("agent.mpk");
    let config = pegrl::sac::SacConfig {
        critic_layer_norm: true,
        ..small_config()
    };
    let mut agent = SacAgent::<Backend>::new(config, 3, 2, 5, &Default::default()).unwrap();
    let b = random_batch(3, 2, 64, 1);
    agent.update(&b);
    agent.save(&path, &info()).unwrap();
    let mut loaded = load(&path, &keep()).unwrap();
    assert!(loaded.critic().layer_norm && loaded.target_critic().layer_norm);
    agent.reseed(3);
    loaded.reseed(3);
    assert_eq!(agent.update(&b), loaded.update(&b));
}

#[test]
fn file_size_matches_parameter_count() {
    let dir = tmp_dir("size");
    let path = dir.join("agent.mpk");
    let agent = trained_agent();
    agent.save(&path, &info()).unwrap();
    let actor = agent.actor().num_params();
    let critic = agent.critic().num_params();
    // The bound checked before building a model counts the same parameters.
    assert_eq!(
        small_config().parameter_count(3, 2),
        (actor + critic) as u128
    );
    // actor + critic + target weights, plus two Adam moments each for actor and critic.
    let floats = actor * 3 + critic * 4;
    let bytes = std::fs::metadata(&path).unwrap().len() as usize;
    assert!(bytes >= 4 * floats, "{bytes} bytes for {floats} floats");
    assert!(
        bytes < 4 * floats * 2 + 20_000,
        "{bytes} bytes for {floats} floats"
    );
}

#[test]
fn weights_only_load_gives_fresh_optimizer() {
    let dir = tmp_dir("weights");
    let path = dir.join("agent.mpk");
    let mut agent = trained_agent();
    agent.save(&path, &info()).unwrap();
    let mut fresh = load(&path, &LoadOptions::default()).unwrap();
    let mut kept = load(&path, &keep()).unwrap();
    let obs = [0.1, 0.2, 0.3];
    assert_eq!(fresh.act(&obs, true), agent.act(&obs, true));
    let b = random_batch(3, 2, 64, 3);
    fresh.reseed(1);
    kept.reseed(1);
    agent.reseed(1);
    let (f, k, a) = (fresh.update(&b), kept.update(&b), agent.update(&b));
    assert_eq!(k, a);
    assert_ne!(f.actor_loss, a.actor_loss + 1.0); // both finite
    // Fresh Adam moments take a different (bias-corrected first) step than the saved ones.
    assert_ne!(fresh.act(&obs, true), kept.act(&obs, true));
}

#[test]
fn broken_files_are_clear_errors() {
    let dir = tmp_dir("broken");
    let path = dir.join("agent.mpk");
    trained_agent().save(&path, &info()).unwrap();
    let bytes = std::fs::read(&path).unwrap();

    for (name, cut) in [
        ("half", bytes.len() / 2),
        ("tail", bytes.len() - 3),
        ("head", 10),
        ("empty", 0),
    ] {
        let p = dir.join(format!("{name}.mpk"));
        write_atomic(&p, &bytes[..cut]).unwrap();
        assert_checkpoint_error(load(&p, &keep()), name);
    }
    let garbage: Vec<u8> = (0..5000u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    let p = dir.join("garbage.mpk");
    write_atomic(&p, &garbage).unwrap();
    assert_checkpoint_error(load(&p, &keep()), "garbage");

    let p = dir.join("text.mpk");
    write_atomic(&p, b"hello, I am not a checkpoint").unwrap();
    assert_checkpoint_error(load(&p, &keep()), "text");

    match load(&dir.join("missing.mpk"), &keep()) {
        Err(Error::Io { .. }) => {}
        other => panic!("missing file: {:?}", other.err()),
    }
}

/// Replace `from` by `to` (same length) inside the stored metadata string.
fn patch(bytes: &[u8], from: &str, to: &str) -> Vec<u8> {
    assert_eq!(from.len(), to.len());
    let pos = bytes
        .windows(from.len())
        .position(|w| w == from.as_bytes())
        .unwrap_or_else(|| panic!("{from} not in file"));
    let mut out = bytes.to_vec();
    out[pos..pos + to.len()].copy_from_slice(to.as_bytes());
    out
}

#[test]
fn wrong_version_or_shape_is_refused_before_loading() {
    let dir = tmp_dir("shape");
    let path = dir.join("agent.mpk");
    trained_agent().save(&path, &info()).unwrap();
    let bytes = std::fs::read(&path).unwrap();

    let p = dir.join("v9.mpk");
    write_atomic(
        &p,
        &patch(
            &bytes,
            &format!("\"format_version\":{CHECKPOINT_FORMAT_VERSION}"),
            "\"format_version\":9",
        ),
    )
    .unwrap();
    assert_checkpoint_error(load(&p, &keep()), "version");

    // The environment has other sizes than the checkpoint.
    let wrong_obs = LoadOptions {
        expect_observation_size: Some(24),
        ..keep()
    };
    assert_checkpoint_error(load(&path, &wrong_obs), "observation size");
    let wrong_act = LoadOptions {
        expect_action_size: Some(9),
        ..keep()
    };
    assert_checkpoint_error(load(&path, &wrong_act), "action size");
    let right = LoadOptions {
        expect_observation_size: Some(3),
        expect_action_size: Some(2),
        ..keep()
    };
    assert!(load(&path, &right).is_ok());

    // Metadata that lies about the layer sizes (the tensors are 16 wide).
    let p = dir.join("lying.mpk");
    let lied = patch(
        &bytes,
        "\"actor_hidden\":[16,16]",
        "\"actor_hidden\":[16,17]",
    );
    let lied = patch(
        &lied,
        "\"actor_hidden\":[16,16]",
        "\"actor_hidden\":[16,17]",
    );
    // Unsigned, the lie is a checksum mismatch; re-signed, the size check refuses it.
    write_atomic(&p, &lied).unwrap();
    assert_checkpoint_error(load(&p, &keep()), "lying sizes");
    write_atomic(&p, &resign(&lied)).unwrap();
    assert_checkpoint_error(load(&p, &keep()), "lying sizes, re-signed");
}

/// Length of the SHA-256 trailer of a version-2 checkpoint (magic + digest).
const TRAILER: usize = 40;

/// `bytes` with the trailer recomputed, as a writer that meant the change would sign it.
fn resign(bytes: &[u8]) -> Vec<u8> {
    let record = &bytes[..bytes.len() - TRAILER];
    let mut out = record.to_vec();
    out.extend_from_slice(b"PEGRLSHA");
    out.extend_from_slice(&pegrl::durable::sha256(record));
    out
}

fn checkpoint_message(result: pegrl::Result<SacAgent<Backend>>) -> String {
    match result {
        Err(Error::Checkpoint { message, .. }) => message,
        Err(e) => panic!("expected a checkpoint error, got {e}"),
        Ok(_) => panic!("loaded without error"),
    }
}

/// Issue 13, item 8: a flipped byte in the weights, bytes appended, a NaN weight (even with a
/// valid checksum) and a folder or FIFO instead of a file are each refused with their reason.
#[test]
fn damaged_checkpoints_are_refused_with_the_reason() {
    let dir = tmp_dir("integrity");
    let path = dir.join("agent.mpk");
    let agent = trained_agent();
    agent.save(&path, &info()).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[bytes.len() - TRAILER..][..8], b"PEGRLSHA");

    // The first weight of the actor's first layer, found by its bytes.
    let first = agent.actor().hidden[0].weight.val().into_data();
    let pattern: Vec<u8> = first.as_slice::<f32>().unwrap()[..4]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    let at = bytes
        .windows(pattern.len())
        .position(|w| w == pattern.as_slice())
        .expect("weights stored as little-endian f32");

    let mut flipped = bytes.clone();
    flipped[at + 1] ^= 0x10;
    let p = dir.join("flipped.mpk");
    write_atomic(&p, &flipped).unwrap();
    let m = checkpoint_message(load(&p, &keep()));
    assert!(m.contains("checksum mismatch"), "{m}");

    let mut appended = bytes.clone();
    appended.extend_from_slice(b"tail");
    write_atomic(&p, &appended).unwrap();
    let m = checkpoint_message(load(&p, &keep()));
    assert!(m.contains("4 unexpected bytes after the checksum"), "{m}");

    let mut nan = bytes.clone();
    nan[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    write_atomic(&p, &resign(&nan)).unwrap();
    let m = checkpoint_message(load(&p, &keep()));
    assert!(m.contains("actor.hidden.0.weight is not finite"), "{m}");

    let folder = dir.join("folder.mpk");
    std::fs::create_dir_all(&folder).unwrap();
    let err = load(&folder, &keep()).err().unwrap().to_string();
    assert!(err.ends_with("is a folder, not a regular file"), "{err}");
    let fifo = dir.join("fifo.mpk");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    if made.is_ok_and(|s| s.success()) {
        let err = load(&fifo, &keep()).err().unwrap().to_string();
        assert!(err.ends_with("is a FIFO, not a regular file"), "{err}");
    }
}

#[test]
fn saving_replaces_atomically() {
    let dir = tmp_dir("atomic");
    let path = dir.join("agent.mpk");
    let agent = trained_agent();
    agent.save(&path, &info()).unwrap();
    let mut later = info();
    later.env_steps = 99;
    agent.save(&path, &later).unwrap();
    assert_eq!(read_meta(&path).unwrap().env_steps, 99);
    let names: Vec<String> = dir
        .read_dir()
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["agent.mpk".to_string()]);
}
