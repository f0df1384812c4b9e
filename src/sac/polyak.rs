//! Polyak averaging of the target critics, in tensors: `θ̄ ← (1 − τ)·θ̄ + τ·θ`.
//!
//! SB3 `common/utils.py` `polyak_update` (in place, SB3 #93). Here a [`ModuleVisitor`] collects
//! the online parameters by [`ParamId`] (on the inner backend, no graph), then a
//! [`ModuleMapper`] rewrites each target parameter. The targets stay on the inner backend;
//! `valid()`, `Param::map`, the optimizer step and record loading all keep parameter ids, so
//! target and online parameters match by id (a host round trip was measured at 7.6 ms per update).

use std::collections::HashMap;

use burn::module::{AutodiffModule, Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::tensor::Tensor;
use burn::tensor::backend::{AutodiffBackend, Backend};

/// Collects online parameters, flattened to 1-D, keyed by id.
struct Collect<B: Backend> {
    params: HashMap<ParamId, Tensor<B, 1>>,
}

impl<B: Backend> ModuleVisitor<B> for Collect<B> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<B, D>>) {
        let t = param.val();
        let n = t.shape().num_elements();
        self.params.insert(param.id, t.reshape([n]));
    }
}

/// Blends each target parameter with the online parameter of the same id.
struct Blend<B: Backend> {
    online: HashMap<ParamId, Tensor<B, 1>>,
    tau: f32,
    missing: usize,
}

impl<B: Backend> ModuleMapper<B> for Blend<B> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<B, D>>) -> Param<Tensor<B, D>> {
        let (id, target, mapper) = param.consume();
        let value = match self.online.remove(&id) {
            Some(source) => {
                let source: Tensor<B, D> = source.reshape(target.shape());
                if self.tau == 1.0 {
                    source
                } else if self.tau == 0.0 {
                    target
                } else {
                    target.mul_scalar(1.0 - self.tau) + source.mul_scalar(self.tau)
                }
            }
            None => {
                self.missing += 1;
                target
            }
        };
        Param::from_mapped_value(id, value, mapper)
    }
}

/// `target ← (1 − τ)·target + τ·online`, matching parameters by id. Returns the updated target
/// and the number of target parameters that had no online counterpart (0 when consistent).
pub fn soft_update<B, M>(target: M::InnerModule, online: &M, tau: f32) -> (M::InnerModule, usize)
where
    B: AutodiffBackend,
    M: AutodiffModule<B>,
{
    soft_update_inner::<B::InnerBackend, M::InnerModule>(target, &online.valid(), tau)
}

/// Same update between two modules on the same (inner) backend.
pub fn soft_update_inner<B: Backend, M: Module<B>>(target: M, online: &M, tau: f32) -> (M, usize) {
    let mut collect = Collect::<B> {
        params: HashMap::new(),
    };
    online.visit(&mut collect);
    let mut blend = Blend {
        online: collect.params,
        tau,
        missing: 0,
    };
    let target = target.map(&mut blend);
    (target, blend.missing)
}
