//! The planner on its own: the Markov chain plans the instructions of a capture session in
//! the built-in living room (only motions whose preconditions hold, balanced towards the
//! paper's motion types), and a compound instruction is decomposed into stages.
//! Run with `cargo run --release -p lingo-planner --example plan_a_session`.

use std::sync::Arc;

use lingo_planner::context::PlanContext;
use lingo_planner::decompose::decompose;
use lingo_planner::{MarkovPlanner, PlanConfig, Planner};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let scene = lingo_scene::builtin::load("living_room")?;
    let context = Arc::new(PlanContext::new(&scene)?);
    let mut planner = MarkovPlanner::new(context, &PlanConfig::with_seed(7))?;
    println!("the first instructions of a session (seed 7):");
    for _ in 0..8 {
        let Some(i) = planner.next_instruction() else { break };
        let object = i.target_object.as_deref().unwrap_or("-");
        println!("  {:>2}. {:<40} [{} / {}]", i.index, i.text, i.motion_type, object);
    }
    let steps = planner.plan(2000);
    let stats = planner.stats();
    println!(
        "after {} more steps: {} motion types, total variation from the target {:.3}",
        steps.len(),
        stats.counts.len(),
        stats.total_variation
    );

    let text = "pick up the cup from the table and drink while sitting on the sofa";
    println!("\n\"{text}\" in stages:");
    for s in decompose(text, &scene)? {
        let goal = s.goal.map(|g| format!("goal ({:.2}, {:.2}, {:.2})", g[0], g[1], g[2]));
        println!("  {} {:<36} {:?} {}", s.step_id, s.step, s.category, goal.unwrap_or_default());
    }
    Ok(())
}
