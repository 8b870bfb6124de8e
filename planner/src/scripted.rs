//! A scripted plan: a fixed instruction sequence read from a JSON file (a list of
//! [`Instruction`]s), used by the capture daemon until the Markov-chain planner lands.

use std::collections::VecDeque;
use std::path::Path;

use crate::{Instruction, Planner};

/// Why a plan file could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScriptedPlanError {
    /// The file could not be read.
    #[error("reading plan {file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The error.
        source: std::io::Error,
    },
    /// The file is not a JSON list of instructions.
    #[error(
        "plan {file}: expected a JSON list of instructions \
             ({{index, text, motion_type, target_object, goal}}): {source}"
    )]
    Json {
        /// The file.
        file: String,
        /// The error, with line and column.
        source: serde_json::Error,
    },
}

/// Plays a fixed list of instructions in order.
#[derive(Debug, Clone, Default)]
pub struct ScriptedPlanner {
    queue: VecDeque<Instruction>,
}

impl ScriptedPlanner {
    /// A plan of these instructions, in this order.
    pub fn new(instructions: Vec<Instruction>) -> ScriptedPlanner {
        ScriptedPlanner { queue: instructions.into() }
    }

    /// Reads a plan from a JSON file holding a list of instructions.
    pub fn from_json_file(path: &Path) -> Result<ScriptedPlanner, ScriptedPlanError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScriptedPlanError::Io { file: file.clone(), source })?;
        let list: Vec<Instruction> = serde_json::from_str(&text)
            .map_err(|source| ScriptedPlanError::Json { file, source })?;
        Ok(ScriptedPlanner::new(list))
    }

    /// Instructions left.
    pub fn remaining(&self) -> usize {
        self.queue.len()
    }
}

impl Planner for ScriptedPlanner {
    fn next_instruction(&mut self) -> Option<Instruction> {
        self.queue.pop_front()
    }

    fn upcoming(&self, n: usize) -> Vec<Instruction> {
        self.queue.iter().take(n).cloned().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn instr(index: u32, text: &str) -> Instruction {
        Instruction {
            index,
            text: text.into(),
            motion_type: "walk".into(),
            target_object: None,
            goal: None,
        }
    }

    #[test]
    fn plays_in_order_and_peeks_without_consuming() {
        let mut p = ScriptedPlanner::new(vec![instr(0, "a"), instr(1, "b"), instr(2, "c")]);
        assert_eq!(p.upcoming(2), vec![instr(0, "a"), instr(1, "b")]);
        assert_eq!(p.next_instruction(), Some(instr(0, "a")));
        assert_eq!(p.upcoming(5), vec![instr(1, "b"), instr(2, "c")]);
        assert_eq!(p.next_instruction(), Some(instr(1, "b")));
        assert_eq!(p.next_instruction(), Some(instr(2, "c")));
        assert_eq!(p.next_instruction(), None);
    }

    #[test]
    fn file_round_trip_and_bad_file_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plan.json");
        let list = vec![instr(0, "sit down"), instr(1, "stand up")];
        std::fs::write(&path, serde_json::to_string(&list).unwrap()).unwrap();
        let mut p = ScriptedPlanner::from_json_file(&path).unwrap();
        assert_eq!(p.remaining(), 2);
        assert_eq!(p.next_instruction(), Some(list[0].clone()));

        std::fs::write(&path, "{\"index\": 0}").unwrap();
        let err = ScriptedPlanner::from_json_file(&path).unwrap_err().to_string();
        assert!(err.contains("plan.json"), "{err}");
        let missing = ScriptedPlanner::from_json_file(&dir.path().join("none.json")).unwrap_err();
        assert!(matches!(missing, ScriptedPlanError::Io { .. }));
    }
}
