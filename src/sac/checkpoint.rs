//! Saving and loading a whole [`SacAgent`] as one `.mpk` file.
//!
//! One Burn record ([`SacRecord`], the shape of Burn's `dqn-agent` learner record) holds the
//! actor, both critics, both target critics, log α, the three optimizer states and a JSON
//! metadata string ([`CheckpointMeta`]). It is encoded in memory with `NamedMpkBytesRecorder`
//! (the named-MessagePack encoding of `NamedMpkFileRecorder<FullPrecisionSettings>`), followed
//! by a trailer holding the SHA-256 of the record, and written through `durable.rs`
//! (temporary file, fsync, rename, fsync of the folder), so a crash never leaves a
//! half-written checkpoint and a damaged one is never loaded.
//!
//! Loading reads the bytes once, decodes only the metadata first and validates format version,
//! checksum (version 2 on: the trailer and nothing after it; version 1: nothing after the record)
//! and sizes *before* the tensors are loaded (Burn accepts a record of other layer sizes
//! silently), then decodes the full record, checks every tensor shape against a
//! freshly built model and every parameter for NaN and infinities (naming the first bad one).
//! Every failure is one `Error::Checkpoint` line.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use super::agent::Slot;
use burn::module::{AutodiffModule, Module, ModuleVisitor, Param};
use burn::optim::Optimizer;
use burn::optim::adaptor::OptimizerAdaptor;
use burn::record::{FullPrecisionSettings, NamedMpkBytesRecorder, Record, Recorder};
use burn::tensor::Tensor;
use burn::tensor::backend::{AutodiffBackend, Backend};
use serde::{Deserialize, Serialize};

use super::adam::FusedAdam;
use super::agent::{SacAgent, ScalarAdam};
use super::config::SacConfig;
use super::networks::{Actor, TwinCritic, lift_actor, lift_critic};
use crate::durable;
use crate::error::{Error, Result};

/// Version of the checkpoint layout; bump when [`SacRecord`] or [`CheckpointMeta`] change.
/// 2: a SHA-256 trailer after the record, and [`Companions`] in the metadata.
/// 3: the averaged actor (`SacRecord::actor_average`, optional).
pub const CHECKPOINT_FORMAT_VERSION: u32 = 3;
/// The oldest layout this build still reads (no trailer, no companions).
pub const OLDEST_READABLE_VERSION: u32 = 1;

/// What ends a version-2 file: this magic, then the SHA-256 of every byte before it.
const TRAILER_MAGIC: &[u8; 8] = b"PEGRLSHA";
const TRAILER_LEN: usize = 8 + 32;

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
    /// The recipe the run was trained from, opaque to the learner (TOML text); absent in
    /// checkpoints of runs without one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recipe: Option<String>,
    /// The last env step of the run's random warm-up, for a run from scratch; a resume before
    /// it goes on acting at random. Absent in fine-tuning runs and in older checkpoints.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random_until: Option<u64>,
    /// The files of the run that belong with this checkpoint (replay buffer, demonstrations,
    /// log), so a resume can refuse or repair a set whose parts are out of step. `None` for
    /// a checkpoint saved on its own, and in version-1 files.
    #[serde(default)]
    pub companions: Option<Companions>,
}

/// The other files of a training run, as they were when the checkpoint was written.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Companions {
    /// The replay buffer file (`<out>.buffer`).
    pub buffer: Option<Companion>,
    /// The demonstrations file (`<out>.demos`); `None`: the run has none.
    pub demos: Option<Companion>,
    /// Length of the CSV log (bytes) once the checkpoint's step was logged.
    pub log_bytes: Option<u64>,
}

/// One file of a checkpoint set: what it holds and the digest of its bytes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Companion {
    /// Transitions stored.
    pub transitions: usize,
    /// File length (bytes).
    pub bytes: u64,
    /// SHA-256 of the file, lowercase hex.
    pub sha256: String,
}

impl Companion {
    /// The digest of `bytes` holding `transitions` transitions.
    pub fn of(bytes: &[u8], transitions: usize) -> Self {
        Self {
            transitions,
            bytes: bytes.len() as u64,
            sha256: durable::sha256_hex(bytes),
        }
    }

    /// Whether `bytes` are the file this digest describes.
    pub fn matches(&self, bytes: &[u8]) -> bool {
        bytes.len() as u64 == self.bytes && durable::sha256_hex(bytes) == self.sha256
    }
}

/// Run facts the caller adds to a checkpoint.
#[derive(Debug, Clone, Default)]
pub struct CheckpointInfo {
    pub env_name: String,
    pub env_steps: u64,
    pub task_config: String,
    pub recipe: Option<String>,
    /// See [`CheckpointMeta::random_until`].
    pub random_until: Option<u64>,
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

type ActorOptimRecord<B> =
    <OptimizerAdaptor<FusedAdam, Actor<B>, B> as Optimizer<Actor<B>, B>>::Record;
type CriticOptimRecord<B> =
    <OptimizerAdaptor<FusedAdam, TwinCritic<B>, B> as Optimizer<TwinCritic<B>, B>>::Record;

/// Everything of a [`SacAgent`], as one Burn record.
#[derive(Record)]
pub struct SacRecord<B: AutodiffBackend> {
    /// [`CheckpointMeta`] as JSON; first field so it can be read alone.
    pub meta: String,
    pub actor: <Actor<B> as Module<B>>::Record,
    /// The averaged actor, lifted like the targets; absent when the run keeps none, and in
    /// files written before it existed.
    pub actor_average: Option<<Actor<B> as Module<B>>::Record>,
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

/// The path (`hidden.0.weight`) of the first float parameter holding a NaN or an infinity.
#[derive(Default)]
struct FirstNonFinite {
    path: Vec<String>,
    found: Option<String>,
}
impl<B: Backend> ModuleVisitor<B> for FirstNonFinite {
    fn enter_module(&mut self, name: &str, _container: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<B, D>>) {
        if self.found.is_some() {
            return;
        }
        let data = param.val().into_data();
        let finite = data.iter::<f32>().all(f32::is_finite);
        if !finite {
            self.found = Some(self.path.join("."));
        }
    }
}
fn first_non_finite<B: Backend, M: Module<B>>(m: &M) -> Option<String> {
    let mut v = FirstNonFinite::default();
    m.visit(&mut v);
    v.found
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
            recipe: info.recipe.clone(),
            random_until: info.random_until,
            companions: None,
        }
    }

    /// The first tensor or scalar of the agent that is NaN or infinite, by name
    /// (`actor.hidden.0.weight`, `log_alpha`), or `None` when all are finite.
    pub fn non_finite(&self) -> Option<String> {
        if !self.log_alpha.is_finite() {
            return Some("log_alpha".into());
        }
        if !(self.alpha_optim.m.is_finite() && self.alpha_optim.v.is_finite()) {
            return Some("the Adam moments of log_alpha".into());
        }
        let named = |prefix: &str, found: Option<String>| found.map(|p| format!("{prefix}.{p}"));
        named("actor", first_non_finite(&*self.actor))
            .or_else(|| {
                let average = self.average.as_ref()?;
                named("actor_average", first_non_finite(average))
            })
            .or_else(|| named("critic", first_non_finite(&*self.critic)))
            .or_else(|| named("target", first_non_finite(&*self.target)))
    }

    /// The checkpoint file's bytes: the record (metadata with `companions`, then every
    /// tensor), then the SHA-256 trailer. Refuses an agent with a non-finite parameter, so a
    /// diverged run can never replace a good checkpoint.
    pub fn encode(
        &self,
        info: &CheckpointInfo,
        companions: Option<Companions>,
    ) -> std::result::Result<(Vec<u8>, CheckpointMeta), String> {
        if let Some(name) = self.non_finite() {
            return Err(format!("refusing to save: {name} is not finite"));
        }
        let meta = CheckpointMeta {
            companions,
            ..self.checkpoint_meta(info)
        };
        let meta_json =
            serde_json::to_string(&meta).map_err(|e| format!("cannot encode metadata: {e}"))?;
        let record = SacRecord::<B> {
            meta: meta_json,
            actor: self.actor.clone().into_record(),
            actor_average: (self.average.clone()).map(|a| lift_actor::<B>(a).into_record()),
            critic: self.critic.clone().into_record(),
            target: lift_critic::<B>(self.target.clone()).into_record(),
            log_alpha: self.log_alpha,
            actor_optim: self.actor_optim.to_record(),
            critic_optim: self.critic_optim.to_record(),
            alpha_optim_m: self.alpha_optim.m,
            alpha_optim_v: self.alpha_optim.v,
            alpha_optim_t: self.alpha_optim.t,
        };
        // The same named-MessagePack encoding as `NamedMpkFileRecorder`, in memory, so the
        // digest is of exactly the bytes written and a full disk is reported as such.
        let mut bytes = NamedMpkBytesRecorder::<FullPrecisionSettings>::new()
            .record(record, ())
            .map_err(|e| format!("cannot encode: {e}"))?;
        let digest = durable::sha256(&bytes);
        bytes.extend_from_slice(TRAILER_MAGIC);
        bytes.extend_from_slice(&digest);
        Ok((bytes, meta))
    }

    /// Write the agent atomically to `path` (temporary file in the same folder, fsync,
    /// rename, fsync of the folder).
    pub fn save(&self, path: &Path, info: &CheckpointInfo) -> Result<CheckpointMeta> {
        let (bytes, meta) = self.encode(info, None).map_err(|m| ckpt_err(path, m))?;
        durable::write_atomic(path, &bytes)?;
        Ok(meta)
    }

    /// Load an agent saved by [`SacAgent::save`], validating it first.
    pub fn load(
        path: &Path,
        device: &B::Device,
        options: &LoadOptions,
    ) -> Result<(Self, CheckpointMeta)> {
        let bytes = read_checkpoint_bytes(path)?;
        let (record_len, meta) = split_checkpoint(path, &bytes)?;
        check_sizes(path, &meta, options)?;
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
        let mut record_bytes = bytes;
        record_bytes.truncate(record_len);
        let loaded = catch_unwind(AssertUnwindSafe(|| {
            agent.load_tensors(path, record_bytes, device, options.keep_optimizer)
        }));
        match loaded {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(_) => return Err(ckpt_err(path, "corrupt file (the decoder failed)")),
        }
        if let Some(name) = agent.non_finite() {
            return Err(ckpt_err(path, format!("stored {name} is not finite")));
        }
        Ok((agent, meta))
    }

    /// Decode the record and move its tensors into `self`, checking every shape.
    fn load_tensors(
        &mut self,
        path: &Path,
        record_bytes: Vec<u8>,
        device: &B::Device,
        keep_optimizer: bool,
    ) -> Result<()> {
        let (actor_shapes, critic_shapes) = (shapes(&*self.actor), shapes(&*self.critic));
        let record: SacRecord<B> = NamedMpkBytesRecorder::<FullPrecisionSettings>::new()
            .load(record_bytes, device)
            .map_err(|e| ckpt_err(path, format!("corrupt or truncated file: {e}")))?;
        let actor = self.actor.clone().load_record(record.actor);
        let average = (record.actor_average).map(|r| self.actor.clone().load_record(r));
        let critic = self.critic.clone().load_record(record.critic);
        let target = self.critic.clone().load_record(record.target);
        if shapes(&actor) != actor_shapes
            || average.as_ref().is_some_and(|a| shapes(a) != actor_shapes)
            || shapes(&critic) != critic_shapes
            || shapes(&target) != critic_shapes
        {
            return Err(ckpt_err(
                path,
                "stored tensor shapes do not match its metadata",
            ));
        }
        if !record.log_alpha.is_finite() {
            return Err(ckpt_err(path, "stored log_alpha is not finite"));
        }
        // Stored or not, the average must share the loaded actor's parameter ids; a run that
        // averages but saved none (not written by this build) starts it from the actor.
        self.average = match average {
            Some(a) => Some(a.valid()),
            None => (self.config.policy_average_tau > 0.0).then(|| actor.valid()),
        };
        self.actor = Slot::new(actor);
        self.critic = Slot::new(critic);
        self.target = Slot::new(target.valid());
        self.log_alpha = record.log_alpha;
        if keep_optimizer {
            self.actor_optim = Self::adam(&self.config).load_record(record.actor_optim);
            self.critic_optim = Self::adam(&self.config).load_record(record.critic_optim);
            self.alpha_optim = ScalarAdam {
                m: record.alpha_optim_m,
                v: record.alpha_optim_v,
                t: record.alpha_optim_t,
            };
        }
        Ok(())
    }
}

/// The observation and action sizes the caller expects, and the metadata's own consistency.
fn check_sizes(path: &Path, meta: &CheckpointMeta, options: &LoadOptions) -> Result<()> {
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
    if meta.sac.actor_hidden != meta.actor_hidden || meta.sac.critic_hidden != meta.critic_hidden {
        return Err(ckpt_err(path, "inconsistent network sizes in metadata"));
    }
    Ok(())
}

/// The bytes of a checkpoint file; a folder, FIFO or device is named as such, never "not
/// found" nor read (a FIFO would block).
fn read_checkpoint_bytes(path: &Path) -> Result<Vec<u8>> {
    durable::read_regular(path)
}

/// Read only the metadata of a checkpoint file (validated format version and checksum).
pub fn read_meta(path: &Path) -> Result<CheckpointMeta> {
    let bytes = read_checkpoint_bytes(path)?;
    split_checkpoint(path, &bytes).map(|(_, meta)| meta)
}

/// Validate the file's layout: the record, then (version 2) the trailer whose digest must
/// match, then nothing. Returns the record's length and the metadata.
fn split_checkpoint(path: &Path, bytes: &[u8]) -> Result<(usize, CheckpointMeta)> {
    // A file that ends in a trailer is checked against it first: damage inside the record
    // can change where the decoder thinks the record ends, and must still read as damage.
    let signed =
        bytes.len() >= TRAILER_LEN && bytes[bytes.len() - TRAILER_LEN..][..8] == TRAILER_MAGIC[..];
    if signed {
        let (record, trailer) = bytes.split_at(bytes.len() - TRAILER_LEN);
        if durable::sha256(record)[..] != trailer[8..] {
            return Err(ckpt_err(
                path,
                "checksum mismatch: the file was damaged after it was written",
            ));
        }
    }
    let mut de = rmp_serde::Deserializer::new(std::io::Cursor::new(bytes));
    let head = Head::deserialize(&mut de).map_err(|e| {
        ckpt_err(
            path,
            format!("not a pegrl checkpoint, or corrupt or truncated ({e})"),
        )
    })?;
    let record_len = de.position() as usize;
    #[derive(Deserialize)]
    struct Version {
        format_version: u32,
    }
    let version: Version = serde_json::from_str(&head.item.meta)
        .map_err(|e| ckpt_err(path, format!("unreadable metadata: {e}")))?;
    let version = version.format_version;
    if !(OLDEST_READABLE_VERSION..=CHECKPOINT_FORMAT_VERSION).contains(&version) {
        return Err(ckpt_err(
            path,
            format!(
                "format version {version} is not supported (this build reads {OLDEST_READABLE_VERSION} to {CHECKPOINT_FORMAT_VERSION})"
            ),
        ));
    }
    let rest = &bytes[record_len..];
    if version >= 2 {
        check_trailer(path, &bytes[..record_len], rest)?;
    } else if !rest.is_empty() {
        return Err(ckpt_err(
            path,
            format!("{} unexpected bytes after the record", rest.len()),
        ));
    }
    let meta = serde_json::from_str(&head.item.meta)
        .map_err(|e| ckpt_err(path, format!("unreadable metadata: {e}")))?;
    Ok((record_len, meta))
}

fn check_trailer(path: &Path, record: &[u8], rest: &[u8]) -> Result<()> {
    if rest.len() < TRAILER_LEN || &rest[..8] != TRAILER_MAGIC {
        return Err(ckpt_err(
            path,
            "no checksum after the record (truncated, or bytes inserted)",
        ));
    }
    if rest.len() > TRAILER_LEN {
        return Err(ckpt_err(
            path,
            format!(
                "{} unexpected bytes after the checksum",
                rest.len() - TRAILER_LEN
            ),
        ));
    }
    if durable::sha256(record)[..] != rest[8..] {
        return Err(ckpt_err(
            path,
            "checksum mismatch: the file was damaged after it was written",
        ));
    }
    Ok(())
}

/// Write raw bytes atomically (used by tests that craft files; also handy for logs).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    durable::write_atomic(path, bytes)
}
