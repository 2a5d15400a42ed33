//! What a learner saves in a checkpoint ([`Saved`]: any module, scalar or optimiser, one
//! burnpack file each, loaded back in place), the learned [`Scalar`] (MASAC's log α), and Adam
//! as openai/maddpg builds it.

use std::path::Path;

use burn::grad_clipping::GradientClippingConfig;
use burn::module::{Module, Param, ParamId};
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::store::RecordError;
use burn::tensor::{Device, Tensor, TensorData};

use crate::algo::settings::{AlgoConfig, ClipMode};
use crate::nets::Mlp;

/// Something a learner saves in a checkpoint and loads back in place (a module, a scalar, an
/// optimiser): one burnpack file each.
pub trait Saved: Send {
    fn save_to(&self, path: &Path) -> Result<(), RecordError>;
    /// Load into this object as built (an optimiser keeps its settings; a module its device).
    fn load_from(&mut self, path: &Path) -> Result<(), RecordError>;
    /// Every parameter value in order (none for an optimiser), for comparisons.
    fn flat_params(&self) -> Vec<f32>;
    /// The record as `Any`, so that a test can read it as the type it is.
    fn as_any(&self) -> &dyn std::any::Any;
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any;
}

/// [`Saved`] for modules: `saved_module!(Mlp, Scalar)`.
#[macro_export]
macro_rules! saved_module {
    ($($t:ty),*) => {$(
        impl $crate::algo::saved::Saved for $t {
            fn save_to(&self, path: &std::path::Path) -> Result<(), burn::store::RecordError> {
                burn::module::Module::save_file(self.clone(), path)
            }
            fn load_from(
                &mut self,
                path: &std::path::Path,
            ) -> Result<(), burn::store::RecordError> {
                *self = burn::module::Module::try_load_file(self.clone(), path)?;
                Ok(())
            }
            fn flat_params(&self) -> Vec<f32> {
                $crate::algo::saved::flat_module(self)
            }
            fn as_any(&self) -> &dyn std::any::Any {
                self
            }
            fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
                self
            }
        }
    )*};
}

saved_module!(Mlp, Scalar);

impl Saved for ModuleOptimizer {
    fn save_to(&self, path: &Path) -> Result<(), RecordError> {
        self.save(path)
    }
    fn load_from(&mut self, path: &Path) -> Result<(), RecordError> {
        *self = self.clone().load(path)?;
        Ok(())
    }
    fn flat_params(&self) -> Vec<f32> {
        Vec::new()
    }
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}

/// A learner's [`AgentLearner::records`](crate::algo::AgentLearner::records) and `records_mut`
/// from one list of `"checkpoint name" => field` (a path of fields: `actor.net`), in file order,
/// and optionally those of an `Option` field's value when it is there:
/// `records!("actor" => actor; if let Some(t) = td3 { "critic2" => critic })` (`t.critic`).
#[macro_export]
macro_rules! records {
    ($($name:literal => $($field:ident).+),* $(,)?
     $(; if let Some($t:ident) = $opt:ident { $($oname:literal => $($ofield:ident).+),* $(,)? })?) => {
        fn records(&self) -> Vec<(&'static str, &dyn $crate::algo::saved::Saved)> {
            #[allow(unused_mut)]
            let mut out: Vec<(&'static str, &dyn $crate::algo::saved::Saved)> =
                vec![$(($name, &self.$($field).+)),*];
            $(if let Some($t) = &self.$opt {
                $(out.push(($oname, &$t.$($ofield).+));)*
            })?
            out
        }
        fn records_mut(
            &mut self,
        ) -> Vec<(&'static str, &mut dyn $crate::algo::saved::Saved)> {
            #[allow(unused_mut)]
            let mut out: Vec<(&'static str, &mut dyn $crate::algo::saved::Saved)> =
                vec![$(($name, &mut self.$($field).+)),*];
            $(if let Some($t) = &mut self.$opt {
                $(out.push(($oname, &mut $t.$($ofield).+));)*
            })?
            out
        }
    };
}

/// Every float parameter of `m`, in visiting order, flattened.
pub fn flat_module<M: Module>(m: &M) -> Vec<f32> {
    struct Collect(Vec<f32>);
    impl burn::module::ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let v = param
                .val()
                .into_data()
                .try_to_vec::<f32>()
                .expect("f32 params");
            self.0.extend(v);
        }
    }
    let mut c = Collect(Vec::new());
    m.visit(&mut c);
    c.0
}

/// One learned scalar (MASAC's log α) as a module, so that Adam steps it and a checkpoint
/// saves it like any network.
#[derive(Module, Debug)]
pub struct Scalar {
    pub value: Param<Tensor<1>>,
}

impl Scalar {
    pub fn new(v: f64, device: &Device) -> Self {
        let t = Tensor::from_data(TensorData::new(vec![v as f32], [1]), device);
        // a fixed id, not burn's unseeded one, so the same seed gives the same checkpoint bytes;
        // unique where ids must be: a scalar is its own module with its own optimiser
        Self {
            value: crate::nets::with_id(
                Param::from_tensor(t),
                ParamId::from(0x5343_414c_4152_0001),
            ),
        }
    }

    /// The value as a `[1]` tensor (on the module's device, with its gradient).
    pub fn get(&self) -> Tensor<1> {
        self.value.val()
    }

    /// The value on the host.
    pub fn host(&self) -> f32 {
        self.value.val().into_data().as_slice::<f32>().expect("f32")[0]
    }
}

/// Adam with TensorFlow's epsilon and per-tensor gradient-norm clipping, as openai/maddpg;
/// under `grad_clip_mode = "global"` without its own clipping (the learner clips every step's
/// gradients together first: [`crate::algo::steps::clip_global`]).
pub fn adam(cfg: &AlgoConfig) -> ModuleOptimizer {
    let clip = (cfg.grad_clip_mode == ClipMode::PerTensor)
        .then(|| GradientClippingConfig::Norm(cfg.grad_clip as f32));
    AdamConfig::new()
        .with_epsilon(cfg.adam_eps as f32)
        .with_grad_clipping(clip)
        .init()
}
