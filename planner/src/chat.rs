//! Optional task decomposition by an OpenAI-compatible chat endpoint, with the LINGO paper's
//! task-planner prompt, a strictly validated reply, and the rules as the fallback.
//!
//! The endpoint is configured by `LINGO_CHAT_URL` (a base such as `http://host:8000`, a base
//! ending in `/v1`, or the full `/v1/chat/completions` address), `LINGO_CHAT_MODEL` (default
//! `gpt-4o`) and `LINGO_CHAT_API_KEY` (sent as a bearer token when set). The client speaks
//! plain HTTP only (no TLS is built in); an `https` address fails and the rules take over.
//!
//! The reply's message content must be a JSON array (optionally inside one Markdown code
//! fence) of objects with exactly the keys `step` (non-empty string), `step_id` (integer,
//! consecutive from 1) and `category` (`locomotion`, `grasp`, `interaction` or `release`). A
//! step that names an object the scene lacks is rejected, and a grasp or a release must name a
//! hand-held object of the scene.

use std::time::Duration;

use lingo_scene::scene::Scene;
use lingo_scene::spec::{Affordance, AnchorKind, InteractionSpec, Mobility, SceneObject};
use serde::Serialize;

use crate::decompose::{
    DecomposeError, Stage, StageCategory, category_of_word, decompose_spec, first_affordance,
    named_hand, named_objects, words,
};

/// Default request timeout, seconds.
pub const DEFAULT_TIMEOUT_S: f64 = 20.0;

/// Where and how to reach the chat endpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct ChatConfig {
    /// The `/v1/chat/completions` address (see [`ChatConfig::endpoint`]).
    pub url: String,
    /// Model name sent in the request.
    pub model: String,
    /// Bearer token, if any.
    pub api_key: Option<String>,
    /// Whole-request timeout.
    pub timeout: Duration,
}

impl ChatConfig {
    /// The configuration from `LINGO_CHAT_URL`, `LINGO_CHAT_MODEL` and `LINGO_CHAT_API_KEY`;
    /// `None` when no URL is set.
    pub fn from_env() -> Option<ChatConfig> {
        let url = std::env::var("LINGO_CHAT_URL").ok().filter(|u| !u.trim().is_empty())?;
        Some(ChatConfig {
            url,
            model: std::env::var("LINGO_CHAT_MODEL").unwrap_or_else(|_| "gpt-4o".to_string()),
            api_key: std::env::var("LINGO_CHAT_API_KEY").ok().filter(|k| !k.is_empty()),
            timeout: Duration::from_secs_f64(DEFAULT_TIMEOUT_S),
        })
    }

    /// The full chat-completions address for the configured URL.
    pub fn endpoint(&self) -> String {
        let u = self.url.trim_end_matches('/');
        if u.ends_with("/chat/completions") {
            u.to_string()
        } else if u.ends_with("/v1") {
            format!("{u}/chat/completions")
        } else {
            format!("{u}/v1/chat/completions")
        }
    }
}

/// Why the endpoint's answer was not used.
#[derive(Debug, thiserror::Error)]
pub enum ChatError {
    /// The request failed (connection, timeout, HTTP status).
    #[error("request to {url} failed: {what}")]
    Http {
        /// The address.
        url: String,
        /// ureq's description (`http status: 500`, `timeout: global`, ...).
        what: String,
    },
    /// The HTTP body is no chat-completions JSON with a message content.
    #[error("reply is no chat completion: {what}")]
    Envelope {
        /// What was wrong.
        what: String,
    },
    /// The message content breaks the expected format.
    #[error("invalid steps: {what}")]
    Steps {
        /// What was wrong, naming the step.
        what: String,
    },
}

/// Who produced a decomposition.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Source {
    /// The rule-based decomposer.
    Rules,
    /// The chat endpoint.
    Chat {
        /// The model asked.
        model: String,
    },
}

/// Stages with where they came from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Decomposition {
    /// The stages.
    pub stages: Vec<Stage>,
    /// Who produced them.
    pub source: Source,
    /// Why the chat endpoint's answer was not used, when one was configured.
    pub fallback_reason: Option<String>,
}

/// The paper's example steps, given to the model as the `text_list` of its prompt.
pub const EXAMPLE_STEPS: &str = r#"[{"step": "walk to the sofa", "step_id": 1, "category": "locomotion"}, {"step": "sit down on the sofa", "step_id": 2, "category": "locomotion"}, {"step": "pick up remote with left hand", "step_id": 3, "category": "grasp"}, {"step": "turn on TV with left hand", "step_id": 4, "category": "interaction"}, {"step": "watch TV", "step_id": 5, "category": "interaction"}]"#;

/// The paper's task-planner prompt for `action`, followed by the objects of the scene.
pub fn prompt(action: &str, spec: &InteractionSpec) -> String {
    let mut objects: Vec<String> =
        spec.objects.iter().map(|o| o.category.replace('_', " ")).collect();
    objects.dedup();
    format!(
        "I need you to help me complete a task now. I will give you a target action. The target \
action is: {action}. You need to give in English a number of steps that I need to complete the \
target action. The steps should be as concise as possible without the need for irrelevant \
attributives. The details of the interaction action are not required. For example, there is no \
need to open the game console. The steps are divided into three categories: locomotion, grasp, \
and interaction, where locomotion only includes the movement of the person's position, Grasp \
only consists of the grabbing and touching of objects, and interaction includes people's \
operations on the appliance (such as listening to music with headphones, turning the door \
handle to open the door (excluding grabbing the door handle)), indicate the hand when it comes \
to hand movements. Please complete this task according to some step examples I gave you. \
Example: {EXAMPLE_STEPS}, output format: [{{\"step\" :,\"step_id\":1,\"category\":}},...], only \
output the final format, no other nonsense. The objects in the scene are: {}.",
        objects.join(", ")
    )
}

/// Asks the endpoint and validates its answer.
pub fn request_stages(
    cfg: &ChatConfig,
    text: &str,
    spec: &InteractionSpec,
) -> Result<Vec<Stage>, ChatError> {
    validate_reply(&complete(cfg, &prompt(text, spec))?, spec)
}

/// Sends one user message to the OpenAI-compatible chat-completions endpoint (temperature 0)
/// and returns the reply's message content; shared by every caller of such an endpoint.
pub fn complete(cfg: &ChatConfig, prompt: &str) -> Result<String, ChatError> {
    let url = cfg.endpoint();
    if !url.starts_with("http://") {
        return Err(ChatError::Http {
            url,
            what: "only plain http:// addresses are supported (this build has no TLS)".into(),
        });
    }
    let body = serde_json::json!({
        "model": cfg.model,
        "temperature": 0,
        "messages": [{ "role": "user", "content": prompt }],
    })
    .to_string();
    let agent: ureq::Agent =
        ureq::Agent::config_builder().timeout_global(Some(cfg.timeout)).build().into();
    let mut req = agent.post(&url).header("Content-Type", "application/json");
    if let Some(k) = &cfg.api_key {
        req = req.header("Authorization", &format!("Bearer {k}"));
    }
    let http = |e: ureq::Error| ChatError::Http { url: url.clone(), what: e.to_string() };
    let mut resp = req.send(body.as_str()).map_err(http)?;
    let reply = resp.body_mut().read_to_string().map_err(http)?;
    let v: serde_json::Value = serde_json::from_str(&reply)
        .map_err(|e| ChatError::Envelope { what: format!("body is not JSON: {e}") })?;
    v.pointer("/choices/0/message/content")
        .and_then(|c| c.as_str())
        .map(str::to_string)
        .ok_or_else(|| ChatError::Envelope { what: "no choices[0].message.content string".into() })
}

/// Strips one surrounding Markdown code fence (```json ... ```), if present.
fn unfence(s: &str) -> &str {
    let t = s.trim();
    if let Some(rest) = t.strip_prefix("```") {
        let rest = rest.strip_prefix("json").unwrap_or(rest);
        if let Some(inner) = rest.trim_end().strip_suffix("```") {
            return inner.trim();
        }
    }
    t
}

/// Validates a reply's message content and turns it into stages with objects, hands and goals.
pub fn validate_reply(content: &str, spec: &InteractionSpec) -> Result<Vec<Stage>, ChatError> {
    let bad = |what: String| ChatError::Steps { what };
    let v: serde_json::Value = serde_json::from_str(unfence(content))
        .map_err(|e| bad(format!("content is not JSON: {e}")))?;
    let arr = v.as_array().ok_or_else(|| bad("content is not a JSON array".into()))?;
    if arr.is_empty() {
        return Err(bad("no steps".into()));
    }
    let mut stages = Vec::with_capacity(arr.len());
    for (k, item) in arr.iter().enumerate() {
        let obj = item.as_object().ok_or_else(|| bad(format!("item {k} is not an object")))?;
        let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
        keys.sort_unstable();
        if keys != ["category", "step", "step_id"] {
            return Err(bad(format!(
                "item {k} has keys {keys:?}, expected category, step, step_id"
            )));
        }
        let step = obj["step"].as_str().map(str::trim).filter(|s| !s.is_empty());
        let step = step.ok_or_else(|| bad(format!("item {k}: step is not a non-empty string")))?;
        let id = obj["step_id"]
            .as_u64()
            .ok_or_else(|| bad(format!("item {k}: step_id is not an integer")))?;
        if id != k as u64 + 1 {
            return Err(bad(format!(
                "item {k}: step_id {id}, expected {} (consecutive from 1)",
                k + 1
            )));
        }
        let category = match obj["category"].as_str() {
            Some("locomotion") => StageCategory::Locomotion,
            Some("grasp") => StageCategory::Grasp,
            Some("interaction") => StageCategory::Interaction,
            Some("release") => StageCategory::Release,
            other => {
                return Err(bad(format!(
                    "step {id}: category {other:?}, expected locomotion, grasp, interaction or \
                     release"
                )));
            }
        };
        for w in words(step) {
            if let Some(cat) = category_of_word(&w)
                && !spec.objects.iter().any(|o| o.category == cat)
            {
                return Err(bad(format!("step {id} '{step}': the scene has no {cat}")));
            }
        }
        let named = named_objects(step, spec);
        let holds = matches!(category, StageCategory::Grasp | StageCategory::Release);
        if holds && !named.iter().any(|o| o.mobility == Mobility::HandHeld) {
            return Err(bad(format!(
                "step {id} '{step}': a grasp or release must name a hand-held object of the scene"
            )));
        }
        stages.push((step.to_string(), id as u32, category, named));
    }
    // Objects, hands and goals, as the rules give them.
    Ok(stages.iter().enumerate().map(|(i, s)| finish_step(s, stages.get(i + 1), spec)).collect())
}

/// A checked step of a reply: text, id, category and the scene objects it names.
type Checked<'a> = (String, u32, StageCategory, Vec<&'a SceneObject>);

/// A checked step with its object, hand, goal and affordance, as the rules give them; a walk
/// ends next to the seat of the step after it (`next`) when that sits on the same object.
fn finish_step(step: &Checked, next: Option<&Checked>, spec: &InteractionSpec) -> Stage {
    let (text, step_id, category, named) = step;
    let object: Option<&SceneObject> = match category {
        StageCategory::Grasp | StageCategory::Release => {
            named.iter().copied().find(|o| o.mobility == Mobility::HandHeld)
        }
        _ => named.first().copied(),
    };
    let affordance = first_affordance(text, spec);
    let seat_aff = affordance.filter(|a| matches!(a, Affordance::Sit | Affordance::Lie));
    let goal = object.and_then(|o| match (category, seat_aff) {
        (StageCategory::Locomotion | StageCategory::Interaction, Some(aff)) => {
            o.anchors(aff, AnchorKind::Pelvis).next().map(|a| a.position)
        }
        (StageCategory::Locomotion, None) => {
            // Walking to where the next step sits, or to the object's first stand anchor.
            let next_seat = next.and_then(|n| {
                n.3.first()
                    .filter(|no| no.id == o.id)
                    .and_then(|no| no.anchors(Affordance::Sit, AnchorKind::Pelvis).next())
            });
            let stands = o
                .interactions
                .iter()
                .flat_map(|x| &x.anchors)
                .filter(|a| a.kind == AnchorKind::Stand);
            match next_seat {
                Some(s) => stands
                    .min_by(|a, b| {
                        let d = |p: [f32; 3]| {
                            (p[0] - s.position[0]).powi(2) + (p[2] - s.position[2]).powi(2)
                        };
                        d(a.position).total_cmp(&d(b.position))
                    })
                    .map(|a| a.position),
                None => stands.map(|a| a.position).next(),
            }
        }
        (StageCategory::Grasp, _) => {
            o.anchors(Affordance::PickUp, AnchorKind::Hand).next().map(|a| a.position)
        }
        (StageCategory::Release, _) => named
            .iter()
            .find_map(|s| s.anchors(Affordance::PutDown, AnchorKind::Hand).next())
            .map(|a| a.position),
        (StageCategory::Interaction, None) => None,
    });
    Stage {
        step: text.clone(),
        step_id: *step_id,
        category: *category,
        hand: named_hand(text),
        object: object.map(|o| o.id.clone()),
        goal: goal.map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]),
        affordance,
    }
}

/// Decomposes `text`: by the chat endpoint when `chat` is given and its answer passes
/// validation, else by the rules, saying why the endpoint's answer was not used.
pub fn decompose_with(
    text: &str,
    scene: &Scene,
    chat: Option<&ChatConfig>,
) -> Result<Decomposition, DecomposeError> {
    let reason = match chat {
        None => None,
        Some(cfg) => match request_stages(cfg, text, &scene.spec) {
            Ok(stages) => {
                return Ok(Decomposition {
                    stages,
                    source: Source::Chat { model: cfg.model.clone() },
                    fallback_reason: None,
                });
            }
            Err(e) => Some(e.to_string()),
        },
    };
    Ok(Decomposition {
        stages: decompose_spec(text, &scene.spec)?,
        source: Source::Rules,
        fallback_reason: reason,
    })
}
