//! Saving and loading a whole [`SacAgent`] as one `.mpk` file.
//!
//! One Burn record ([`SacRecord`], the shape of Burn's `dqn-agent` learner record) holds the
//! actor, both critics, both target critics, log α, the three optimizer states and a JSON
//! metadata string ([`CheckpointMeta`]). It is written with
//! `NamedMpkFileRecorder<FullPrecisionSettings>` to a temporary file in the target's folder,
//! synced, then renamed over the target, so a crash never leaves a half-written checkpoint.
//!
//! Loading reads the bytes once, decodes only the metadata first and validates format version
//! and sizes *before* the tensors are loaded (Burn accepts a record of other layer sizes
//! silently), then decodes the full record with `NamedMpkBytesRecorder` (the same
//! named-MessagePack encoding as the file recorder), and finally checks every tensor shape
//! against a freshly built model. Every failure is one `Error::Checkpoint` line.

use std::io::Write;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use burn::module::{AutodiffModule, Module, ModuleVisitor, Param};
use burn::optim::Adam;
use burn::optim::Optimizer;
use burn::optim::adaptor::OptimizerAdaptor;
use burn::record::{
    FullPrecisionSettings, NamedMpkBytesRecorder, NamedMpkFileRecorder, Record, Recorder,
};
use burn::tensor::Tensor;
use burn::tensor::backend::{AutodiffBackend, Backend};
use serde::{Deserialize, Serialize};

use super::agent::{SacAgent, ScalarAdam};
use super::config::SacConfig;
use super::networks::{Actor, TwinCritic, lift_critic};
use crate::error::{Error, Result};

/// Version of the checkpoint layout; bump when [`SacRecord`] or [`CheckpointMeta`] change.
pub const CHECKPOINT_FORMAT_VERSION: u32 = 1;

/// What a checkpoint says about itself; stored as JSON inside the record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    pub format_version: u32,
    /// Robot / environment the agent was trained on (e.g. "ur5e", "pendulum").
    pub env_name: String,
    /// Environment steps taken by the agent so far.
    pub env_steps: u64,
    pub observation_size: usize,
    pub action_size: usize,
    pub actor_hidden: Vec<usize>,
    pub critic_hidden: Vec<usize>,
    /// Number of parameters of actor + twin critics (targets have as many as the critics).
    pub parameter_count: usize,
    pub sac: SacConfig,
    /// The task configuration the run used, opaque to the learner (e.g. TOML text).
    pub task_config: String,
}

/// Run facts the caller adds to a checkpoint.
#[derive(Debug, Clone, Default)]
pub struct CheckpointInfo {
    pub env_name: String,
    pub env_steps: u64,
    pub task_config: String,
}

/// How to load a checkpoint.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// Fail unless the checkpoint's observation size is this.
    pub expect_observation_size: Option<usize>,
    /// Fail unless the checkpoint's action size is this.
    pub expect_action_size: Option<usize>,
    /// Restore the optimizer moments (resume). Default: fresh moments (fine-tuning, SPEC).
    pub keep_optimizer: bool,
    /// Seed of the agent's sampling noise after loading.
    pub seed: u64,
}

type ActorOptimRecord<B> = <OptimizerAdaptor<Adam, Actor<B>, B> as Optimizer<Actor<B>, B>>::Record;
type CriticOptimRecord<B> =
    <OptimizerAdaptor<Adam, TwinCritic<B>, B> as Optimizer<TwinCritic<B>, B>>::Record;

/// Everything of a [`SacAgent`], as one Burn record.
#[derive(Record)]
pub struct SacRecord<B: AutodiffBackend> {
    /// [`CheckpointMeta`] as JSON; first field so it can be read alone.
    pub meta: String,
    pub actor: <Actor<B> as Module<B>>::Record,
    pub critic: <TwinCritic<B> as Module<B>>::Record,
    /// Target critics, lifted to the autodiff backend for storage (same ids).
    pub target: <TwinCritic<B> as Module<B>>::Record,
    pub log_alpha: f32,
    pub actor_optim: ActorOptimRecord<B>,
    pub critic_optim: CriticOptimRecord<B>,
    pub alpha_optim_m: f64,
    pub alpha_optim_v: f64,
    pub alpha_optim_t: u64,
}

/// Just enough of the stored layout to read the metadata without the tensors.
#[derive(Deserialize)]
struct Head {
    item: HeadItem,
}
#[derive(Deserialize)]
struct HeadItem {
    meta: String,
}

fn ckpt_err(path: &Path, message: impl Into<String>) -> Error {
    Error::Checkpoint {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Shapes of every float parameter, in visiting order.
struct Shapes(Vec<Vec<usize>>);
impl<B: Backend> ModuleVisitor<B> for Shapes {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<B, D>>) {
        self.0.push(param.val().dims().to_vec());
    }
}
fn shapes<B: Backend, M: Module<B>>(m: &M) -> Vec<Vec<usize>> {
    let mut s = Shapes(Vec::new());
    m.visit(&mut s);
    s.0
}

impl<B: AutodiffBackend> SacAgent<B> {
    /// The metadata this agent would be saved with.
    pub fn checkpoint_meta(&self, info: &CheckpointInfo) -> CheckpointMeta {
        CheckpointMeta {
            format_version: CHECKPOINT_FORMAT_VERSION,
            env_name: info.env_name.clone(),
            env_steps: info.env_steps,
            observation_size: self.obs_size,
            action_size: self.action_size,
            actor_hidden: self.config.actor_hidden.clone(),
            critic_hidden: self.config.critic_hidden.clone(),
            parameter_count: self.actor.num_params() + self.critic.num_params(),
            sac: self.config.clone(),
            task_config: info.task_config.clone(),
        }
    }

    /// Write the agent atomically to `path` (temporary file in the same folder, then rename).
    pub fn save(&self, path: &Path, info: &CheckpointInfo) -> Result<CheckpointMeta> {
        let meta = self.checkpoint_meta(info);
        let meta_json = serde_json::to_string(&meta)
            .map_err(|e| ckpt_err(path, format!("cannot encode metadata: {e}")))?;
        let record = SacRecord::<B> {
            meta: meta_json,
            actor: self.actor.clone().into_record(),
            critic: self.critic.clone().into_record(),
            target: lift_critic::<B>(self.target.clone()).into_record(),
            log_alpha: self.log_alpha,
            actor_optim: self.actor_optim.to_record(),
            critic_optim: self.critic_optim.to_record(),
            alpha_optim_m: self.alpha_optim.m,
            alpha_optim_v: self.alpha_optim.v,
            alpha_optim_t: self.alpha_optim.t,
        };
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&dir).map_err(|source| Error::Io {
            path: dir.clone(),
            source,
        })?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| ckpt_err(path, "not a file path"))?;
        // Ends in `.mpk` so the file recorder keeps the name as given.
        let tmp = dir.join(format!(".{name}.{}.partial.mpk", std::process::id()));
        let result = (|| {
            NamedMpkFileRecorder::<FullPrecisionSettings>::new()
                .record(record, tmp.clone())
                .map_err(|e| ckpt_err(path, format!("cannot write: {e}")))?;
            let f = std::fs::OpenOptions::new()
                .append(true)
                .open(&tmp)
                .map_err(|source| Error::Io {
                    path: tmp.clone(),
                    source,
                })?;
            f.sync_all().map_err(|source| Error::Io {
                path: tmp.clone(),
                source,
            })?;
            std::fs::rename(&tmp, path).map_err(|source| Error::Io {
                path: path.to_path_buf(),
                source,
            })
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result?;
        Ok(meta)
    }

    /// Load an agent saved by [`SacAgent::save`], validating it first.
    pub fn load(
        path: &Path,
        device: &B::Device,
        options: &LoadOptions,
    ) -> Result<(Self, CheckpointMeta)> {
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let meta = read_meta_bytes(path, &bytes)?;
        if let Some(o) = options.expect_observation_size
            && o != meta.observation_size
        {
            return Err(ckpt_err(
                path,
                format!(
                    "observation size {} does not match the environment's {o}",
                    meta.observation_size
                ),
            ));
        }
        if let Some(a) = options.expect_action_size
            && a != meta.action_size
        {
            return Err(ckpt_err(
                path,
                format!(
                    "action size {} does not match the environment's {a}",
                    meta.action_size
                ),
            ));
        }
        if meta.sac.actor_hidden != meta.actor_hidden
            || meta.sac.critic_hidden != meta.critic_hidden
        {
            return Err(ckpt_err(path, "inconsistent network sizes in metadata"));
        }
        let mut agent = Self::new(
            meta.sac.clone(),
            meta.observation_size,
            meta.action_size,
            options.seed,
            device,
        )
        .map_err(|e| ckpt_err(path, format!("invalid stored configuration: {e}")))?;
        let expected_count = agent.actor.num_params() + agent.critic.num_params();
        if expected_count != meta.parameter_count {
            return Err(ckpt_err(
                path,
                format!(
                    "metadata says {} parameters, its network sizes give {expected_count}",
                    meta.parameter_count
                ),
            ));
        }
        let (actor_shapes, critic_shapes) = (shapes(&agent.actor), shapes(&agent.critic));

        let loaded = catch_unwind(AssertUnwindSafe(|| -> Result<()> {
            let record: SacRecord<B> = NamedMpkBytesRecorder::<FullPrecisionSettings>::new()
                .load(bytes, device)
                .map_err(|e| ckpt_err(path, format!("corrupt or truncated file: {e}")))?;
            let actor = agent.actor.clone().load_record(record.actor);
            let critic = agent.critic.clone().load_record(record.critic);
            let target = agent.critic.clone().load_record(record.target);
            if shapes(&actor) != actor_shapes
                || shapes(&critic) != critic_shapes
                || shapes(&target) != critic_shapes
            {
                return Err(ckpt_err(
                    path,
                    "stored tensor shapes do not match its metadata",
                ));
            }
            if !record.log_alpha.is_finite() {
                return Err(ckpt_err(path, "stored log α is not finite"));
            }
            agent.actor = actor;
            agent.critic = critic;
            agent.target = target.valid();
            agent.log_alpha = record.log_alpha;
            if options.keep_optimizer {
                agent.actor_optim = Self::adam(&agent.config).load_record(record.actor_optim);
                agent.critic_optim = Self::adam(&agent.config).load_record(record.critic_optim);
                agent.alpha_optim = ScalarAdam {
                    m: record.alpha_optim_m,
                    v: record.alpha_optim_v,
                    t: record.alpha_optim_t,
                };
            }
            Ok(())
        }));
        match loaded {
            Ok(Ok(())) => Ok((agent, meta)),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(ckpt_err(path, "corrupt file (the decoder failed)")),
        }
    }
}

/// Read only the metadata of a checkpoint file (validated format version).
pub fn read_meta(path: &Path) -> Result<CheckpointMeta> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_meta_bytes(path, &bytes)
}

fn read_meta_bytes(path: &Path, bytes: &[u8]) -> Result<CheckpointMeta> {
    let head: Head = rmp_serde::from_slice(bytes).map_err(|e| {
        ckpt_err(
            path,
            format!("not a pegrl checkpoint, or corrupt or truncated ({e})"),
        )
    })?;
    #[derive(Deserialize)]
    struct Version {
        format_version: u32,
    }
    let version: Version = serde_json::from_str(&head.item.meta)
        .map_err(|e| ckpt_err(path, format!("unreadable metadata: {e}")))?;
    if version.format_version != CHECKPOINT_FORMAT_VERSION {
        return Err(ckpt_err(
            path,
            format!(
                "format version {} is not supported (this build reads {CHECKPOINT_FORMAT_VERSION})",
                version.format_version
            ),
        ));
    }
    serde_json::from_str(&head.item.meta)
        .map_err(|e| ckpt_err(path, format!("unreadable metadata: {e}")))
}

/// Write raw bytes atomically (used by tests that craft files; also handy for logs).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let tmp = dir.join(format!(
        ".{}.{}.partial",
        path.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        std::process::id()
    ));
    let io = |source, p: &Path| Error::Io {
        path: p.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::create(&tmp).map_err(|e| io(e, &tmp))?;
    f.write_all(bytes).map_err(|e| io(e, &tmp))?;
    f.sync_all().map_err(|e| io(e, &tmp))?;
    std::fs::rename(&tmp, path).map_err(|e| io(e, path))
}
