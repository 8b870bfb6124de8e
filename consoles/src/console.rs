//! One console: its model, its client and the view of its role. Each frame it takes what the
//! client received, applies it to the model, reads the role's keys and draws the role's view
//! ([`crate::actor`], [`crate::controller`], [`crate::assistant`]).

use std::time::{Duration, Instant};

use lingo_scene::InteractionSpec;
use lingo_schemas::{ClientBody, Hand, Role, ServerMessage};

use crate::client::{Client, Connection};
use crate::model::ConsoleModel;
use crate::theme;

/// How long after a mark the assistant may still undo it.
pub const UNDO_WINDOW: Duration = Duration::from_secs(5);

/// A grasp or release this console sent.
#[derive(Debug, Clone, PartialEq)]
pub struct Mark {
    /// The client message id.
    pub msg_id: u64,
    /// The recorded event's id, once acknowledged.
    pub event_id: Option<u64>,
    /// When it was sent.
    pub at: Instant,
    /// Which hand.
    pub hand: Hand,
    /// `grasp` or `release`.
    pub grasp: bool,
    /// The object.
    pub object_id: String,
    /// Whether an undo was sent for it.
    pub undone: bool,
}

/// Per-role state of the views.
#[derive(Debug, Clone, Default)]
pub struct ViewState {
    /// Controller: the name of the next take.
    pub take_name: String,
    /// Assistant: the object chosen for each hand (`None`: the nearest).
    pub chosen: [Option<String>; 2],
    /// Assistant: marks sent, newest last.
    pub marks: Vec<Mark>,
}

/// A console of one role.
pub struct Console {
    /// What the console knows of the session.
    pub model: ConsoleModel,
    /// The scene's spec (objects for the map and the assistant), when given.
    pub spec: Option<InteractionSpec>,
    /// Per-role view state.
    pub view: ViewState,
    /// Every message this console queued, with its id, oldest first.
    pub sent: Vec<(u64, ClientBody)>,
    client: Option<Client>,
    next_offline_id: u64,
    theme_applied: bool,
}

impl std::fmt::Debug for Console {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Console").field("role", &self.model.role).finish()
    }
}

impl Console {
    /// A console of `role` talking through `client` (none: an offline console fed by hand,
    /// for screenshots and tests).
    pub fn new(role: Role, client: Option<Client>, spec: Option<InteractionSpec>) -> Console {
        Console {
            model: ConsoleModel::new(role),
            spec,
            view: ViewState { take_name: "take".into(), ..ViewState::default() },
            sent: Vec::new(),
            client,
            next_offline_id: 1,
            theme_applied: false,
        }
    }

    /// The console's role.
    pub fn role(&self) -> Role {
        self.model.role
    }

    /// The client, when online.
    pub fn client(&self) -> Option<&Client> {
        self.client.as_ref()
    }

    /// Queues a message; returns its id.
    pub fn send(&mut self, body: ClientBody) -> u64 {
        let id = match &self.client {
            Some(c) => c.send(body.clone()),
            None => {
                self.next_offline_id += 1;
                self.next_offline_id - 1
            }
        };
        if let ClientBody::Grasp { hand, object_id } | ClientBody::Release { hand, object_id } =
            &body
        {
            self.view.marks.push(Mark {
                msg_id: id,
                event_id: None,
                at: Instant::now(),
                hand: *hand,
                grasp: matches!(body, ClientBody::Grasp { .. }),
                object_id: object_id.clone(),
                undone: false,
            });
        }
        self.sent.push((id, body));
        id
    }

    /// Applies a server message (what the client does each frame; tests and screenshots call
    /// it directly).
    pub fn apply(&mut self, msg: ServerMessage) {
        if let ServerMessage::Ack { id, event_id: Some(e), .. } = &msg
            && let Some(m) = self.view.marks.iter_mut().find(|m| m.msg_id == *id)
        {
            m.event_id = Some(*e);
        }
        self.model.apply(msg);
    }

    /// Takes what the client received and its connection state.
    pub fn poll(&mut self) {
        let Some(client) = &self.client else { return };
        let msgs = client.drain();
        self.model.connection = client.connection();
        for m in msgs {
            self.apply(m);
        }
    }

    /// The newest mark that may still be undone at `now`.
    pub fn undoable(&self, now: Instant) -> Option<&Mark> {
        self.view
            .marks
            .iter()
            .rev()
            .find(|m| !m.undone)
            .filter(|m| m.event_id.is_some() && now.duration_since(m.at) <= UNDO_WINDOW)
    }

    /// Sends the undo of the newest mark, when it is still within [`UNDO_WINDOW`]: a
    /// `correction` that names the mark's event, never a deletion.
    pub fn undo_last(&mut self, now: Instant) -> Option<u64> {
        let event_id = self.undoable(now)?.event_id?;
        if let Some(m) = self.view.marks.iter_mut().rev().find(|m| !m.undone) {
            m.undone = true;
        }
        Some(self.send(ClientBody::Correction {
            of: event_id,
            action: lingo_schemas::CorrectionAction::Undo,
        }))
    }

    /// Draws one frame of the console into `ui` (its whole area).
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        if !self.theme_applied {
            theme::apply(ui.ctx());
            self.theme_applied = true;
        }
        self.poll();
        match self.model.role {
            Role::Actor => crate::actor::show(self, ui),
            Role::Controller => crate::controller::show(self, ui),
            Role::Assistant => crate::assistant::show(self, ui),
        }
    }

    /// Installs the repaint callback so a server message wakes the UI at once.
    pub fn wake_on_messages(&self, ctx: &egui::Context) {
        if let Some(c) = &self.client {
            let ctx = ctx.clone();
            c.set_repaint(move || ctx.request_repaint());
        }
    }
}

/// The connection badge every console shows in its top bar.
pub fn connection_badge(ui: &mut egui::Ui, model: &ConsoleModel) {
    let (colour, text) = match &model.connection {
        Connection::Connected => (theme::OK, "connected".to_string()),
        Connection::Connecting { attempt } => {
            (theme::WARN, format!("connecting (attempt {attempt})"))
        }
        Connection::Lost { reason } => (theme::BAD, format!("reconnecting: {reason}")),
        Connection::Refused { .. } => (theme::BAD, "refused".to_string()),
    };
    ui.label(egui::RichText::new(text).color(colour).strong());
}

/// The refusal panel: a wrong token or role, in words, where the console's content would be.
/// Returns true when it was shown (the caller then draws nothing else).
pub fn refusal_panel(ui: &mut egui::Ui, model: &ConsoleModel) -> bool {
    let Connection::Refused { reason } = &model.connection else { return false };
    let size = theme::scaled(ui, 0.04, 16.0, 40.0);
    ui.add_space(size);
    ui.vertical_centered(|ui| {
        ui.label(theme::big("Cannot join the session", size * 1.3, theme::BAD));
        ui.add_space(size / 2.0);
        ui.label(theme::big(reason.clone(), size * 0.7, theme::TEXT));
        ui.add_space(size / 2.0);
        ui.label(theme::big(
            "The console retries by itself; fix the token file or restart the daemon.",
            size * 0.5,
            theme::MUTED,
        ));
    });
    true
}

/// The top bar: role name, take, connection.
pub fn top_bar(ui: &mut egui::Ui, model: &ConsoleModel) {
    egui::Panel::top("top_bar").show(ui, |ui| {
        ui.horizontal(|ui| {
            ui.label(egui::RichText::new(format!("lingo {}", model.role.as_str())).strong());
            ui.separator();
            match model.take_id() {
                Some(t) => ui.label(egui::RichText::new(format!("REC {t}")).color(theme::BAD)),
                None => ui.label(egui::RichText::new("no take running").color(theme::MUTED)),
            };
            ui.separator();
            connection_badge(ui, model);
        });
        // On every console, actor's included: a take whose recorder failed records nothing.
        if let Some(f) = model.recorder_failure() {
            let text = format!("RECORDER FAILED: recording stopped ({f})");
            ui.label(egui::RichText::new(text).color(theme::BAD).strong());
        }
    });
}

/// True when no text field has the keyboard, so single-key shortcuts may act.
pub fn keys_free(ui: &egui::Ui) -> bool {
    !ui.ctx().egui_wants_keyboard_input()
}
