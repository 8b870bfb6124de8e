//! Walks over a module's parameters: the EMA of the weights, and the per-parameter gradient
//! check of the learning tests.

use lingo_model::burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use lingo_model::burn::tensor::{Gradients, Tensor};

/// Collects every float parameter, flattened and without autodiff, in visiting order.
struct Flatten(Vec<Tensor<1>>);

impl ModuleVisitor for Flatten {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val().inner();
        let n = t.shape().num_elements();
        self.0.push(t.reshape([n]));
    }
}

/// Moves each parameter of the EMA towards the matching one of the model.
struct EmaStep {
    src: std::vec::IntoIter<Tensor<1>>,
    decay: f64,
}

impl ModuleMapper for EmaStep {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let Some(src) = self.src.next() else { return param };
        let decay = self.decay;
        param.map(|e| {
            let shape = e.shape();
            let s: Tensor<D> = src.reshape(shape);
            e.mul_scalar(decay) + s.mul_scalar(1.0 - decay)
        })
    }
}

/// `ema ← decay·ema + (1 − decay)·model`, parameter by parameter (same architecture).
pub fn ema_update<M: Module>(ema: M, model: &M, decay: f64) -> M {
    let mut f = Flatten(Vec::new());
    model.visit(&mut f);
    ema.map(&mut EmaStep { src: f.0.into_iter(), decay })
}

/// The largest absolute difference between two modules' parameters.
pub fn max_param_diff<M: Module>(a: &M, b: &M) -> f32 {
    let (mut fa, mut fb) = (Flatten(Vec::new()), Flatten(Vec::new()));
    a.visit(&mut fa);
    b.visit(&mut fb);
    fa.0.into_iter()
        .zip(fb.0)
        .map(|(x, y)| (x - y).abs().max().into_scalar::<f32>())
        .fold(0.0, f32::max)
}

/// Per parameter (by module path): whether its gradient exists and is not all zero.
struct GradCheck<'a> {
    grads: &'a Gradients,
    path: Vec<String>,
    out: Vec<(String, bool)>,
}

impl ModuleVisitor for GradCheck<'_> {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let nonzero = param
            .val()
            .grad(self.grads)
            .map(|g| g.abs().sum().into_scalar::<f32>() > 0.0)
            .unwrap_or(false);
        let name =
            self.path.iter().filter(|p| !p.is_empty()).cloned().collect::<Vec<_>>().join(".");
        self.out.push((name, nonzero));
    }
}

/// Every float parameter of `m` with whether `grads` gives it a nonzero gradient.
pub fn gradient_report<M: Module>(m: &M, grads: &Gradients) -> Vec<(String, bool)> {
    let mut v = GradCheck { grads, path: Vec::new(), out: Vec::new() };
    m.visit(&mut v);
    v.out
}
