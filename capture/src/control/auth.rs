//! Console authentication: one random token per role, generated when the daemon starts,
//! written to one file per role in a private directory (`<role>.token`, mode 0600, so each
//! console machine holds only its own role's token), and checked in constant time at the
//! WebSocket upgrade (`Authorization: Bearer <token>` header, or `?token=` for browsers).

use std::io::Write;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use lingo_schemas::Role;
use serde::{Deserialize, Serialize};
use subtle::ConstantTimeEq;

/// Bytes of randomness per token (written as 64 hex digits).
pub const TOKEN_BYTES: usize = 32;

/// Why tokens could not be made or stored.
#[derive(Debug, thiserror::Error)]
pub enum AuthError {
    /// The operating system gave no randomness.
    #[error("no randomness for tokens: {0}")]
    Random(String),
    /// The tokens file could not be written.
    #[error("writing tokens file {file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The error.
        source: std::io::Error,
    },
    /// The tokens file could not be read or parsed.
    #[error("reading tokens file {file}: {message}")]
    Read {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
}

/// The tokens of the three roles (written one file per role by [`Tokens::write_dir`]).
#[derive(Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tokens {
    /// Token of the actor console.
    pub actor: String,
    /// Token of the controller console.
    pub controller: String,
    /// Token of the assistant console.
    pub assistant: String,
}

impl std::fmt::Debug for Tokens {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never print secrets into logs.
        f.write_str("Tokens { .. }")
    }
}

fn random_token() -> Result<String, AuthError> {
    let mut bytes = [0u8; TOKEN_BYTES];
    getrandom::fill(&mut bytes).map_err(|e| AuthError::Random(e.to_string()))?;
    Ok(hex::encode(bytes))
}

impl Tokens {
    /// Three fresh random tokens.
    pub fn generate() -> Result<Tokens, AuthError> {
        Ok(Tokens {
            actor: random_token()?,
            controller: random_token()?,
            assistant: random_token()?,
        })
    }

    /// The token of a role.
    pub fn token(&self, role: Role) -> &str {
        match role {
            Role::Actor => &self.actor,
            Role::Controller => &self.controller,
            Role::Assistant => &self.assistant,
        }
    }

    /// The role whose token equals `presented`, compared in constant time against every
    /// role (the time taken does not depend on where a wrong token differs).
    pub fn role_of(&self, presented: &str) -> Option<Role> {
        let mut found = None;
        for role in Role::ALL {
            let expected = self.token(role).as_bytes();
            // `ct_eq` on slices of unequal length returns false without comparing bytes; the
            // length of a token is public (always 64 hex digits).
            if bool::from(expected.ct_eq(presented.as_bytes())) {
                found = Some(role);
            }
        }
        found
    }

    /// Writes one file per role into `dir`, `<role>.token`, each holding only that role's
    /// token (see [`RoleToken`]), so a console machine is given its own role's file and
    /// nothing more. `dir` is made private (0700) and must be a real directory, not a link;
    /// each file is written atomically with mode 0600: a new file created exclusively (which
    /// never follows a link), fsynced, renamed over the old one, and the directory fsynced.
    /// A link planted at a file's path is replaced, not followed.
    pub fn write_dir(&self, dir: &Path) -> Result<(), AuthError> {
        private_dir(dir)?;
        for role in Role::ALL {
            let entry = RoleToken { role, token: self.token(role).to_string() };
            let text = serde_json::to_string_pretty(&entry).map_err(|e| AuthError::Io {
                file: dir.display().to_string(),
                source: std::io::Error::other(e.to_string()),
            })?;
            write_private(&role_file(dir, role), text.as_bytes())?;
        }
        let sync = std::fs::File::open(dir).and_then(|d| d.sync_all());
        sync.map_err(|source| AuthError::Io { file: dir.display().to_string(), source })
    }

    /// Reads the three role files of a directory written by [`Tokens::write_dir`] (for
    /// in-process callers and tests; a console reads only its own with [`read_role_token`]).
    pub fn read_dir(dir: &Path) -> Result<Tokens, AuthError> {
        Ok(Tokens {
            actor: read_role_token(dir, Role::Actor)?,
            controller: read_role_token(dir, Role::Controller)?,
            assistant: read_role_token(dir, Role::Assistant)?,
        })
    }
}

/// One role's tokens file, `<dir>/<role>.token`: `{"role": "controller", "token": "…"}`.
#[derive(Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RoleToken {
    /// The role the token is for.
    pub role: Role,
    /// The token.
    pub token: String,
}

/// The path of `role`'s file in a tokens directory.
pub fn role_file(dir: &Path, role: Role) -> PathBuf {
    dir.join(format!("{}.token", role.as_str()))
}

/// `role`'s token from `path`: a role file (`<role>.token`, which must name that role), a
/// tokens directory (its `<role>.token` only), or, for daemons older than the role files, a
/// combined `{actor, controller, assistant}` file (its `role` entry).
pub fn read_role_token(path: &Path, role: Role) -> Result<String, AuthError> {
    let file = if path.is_dir() { role_file(path, role) } else { path.to_path_buf() };
    let name = file.display().to_string();
    let bad = |message: String| AuthError::Read { file: name.clone(), message };
    let text = std::fs::read_to_string(&file).map_err(|e| bad(e.to_string()))?;
    let value: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| bad(format!("expected {{\"role\", \"token\"}} JSON: {e}")))?;
    if let Ok(entry) = serde_json::from_value::<RoleToken>(value.clone()) {
        if entry.role != role {
            return Err(bad(format!(
                "this is the {} token's file, not the {}'s",
                entry.role.as_str(),
                role.as_str()
            )));
        }
        return Ok(entry.token);
    }
    match value.get(role.as_str()).and_then(|v| v.as_str()) {
        Some(token) => Ok(token.to_string()),
        None => Err(bad(format!("expected {{\"role\", \"token\"}} of role {}", role.as_str()))),
    }
}

/// Creates `dir` if needed and makes it private (0700); refuses a link or a non-directory.
fn private_dir(dir: &Path) -> Result<(), AuthError> {
    let io = |source| AuthError::Io { file: dir.display().to_string(), source };
    match std::fs::symlink_metadata(dir) {
        Ok(m) if m.file_type().is_symlink() || !m.is_dir() => {
            return Err(io(std::io::Error::other(
                "the tokens directory is a link or not a directory; refusing to write tokens there",
            )));
        }
        Ok(_) => {}
        Err(_) => {
            if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent).map_err(io)?;
            }
            std::fs::DirBuilder::new().mode(0o700).create(dir).map_err(io)?;
        }
    }
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700)).map_err(io)
}

/// Writes `bytes` to `path` (mode 0600) through an exclusively created temporary file beside
/// it, fsynced and renamed over `path`.
fn write_private(path: &Path, bytes: &[u8]) -> Result<(), AuthError> {
    let io = |source| AuthError::Io { file: path.display().to_string(), source };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    // A leftover of a killed run (the directory is private: nobody else made it).
    let _ = std::fs::remove_file(&tmp);
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&tmp)
        .map_err(io)?;
    file.set_permissions(std::fs::Permissions::from_mode(0o600)).map_err(io)?;
    file.write_all(bytes).map_err(io)?;
    file.sync_all().map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// The token a WebSocket upgrade request presents: the `Authorization: Bearer` header, or
/// else a `token` query parameter of the request URI.
pub fn presented_token(authorization: Option<&str>, query: Option<&str>) -> Option<String> {
    if let Some(value) = authorization {
        let value = value.trim();
        if let Some(rest) = value.strip_prefix("Bearer ").or_else(|| value.strip_prefix("bearer "))
        {
            return Some(rest.trim().to_string());
        }
    }
    query?
        .split('&')
        .filter_map(|pair| pair.split_once('='))
        .find(|(k, _)| *k == "token")
        .map(|(_, v)| v.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_distinct_and_map_to_their_roles() {
        let t = Tokens::generate().unwrap();
        assert_eq!(t.actor.len(), 2 * TOKEN_BYTES);
        assert_ne!(t.actor, t.controller);
        assert_ne!(t.controller, t.assistant);
        for role in Role::ALL {
            assert_eq!(t.role_of(t.token(role)), Some(role));
        }
        let mut wrong = t.controller.clone();
        wrong.replace_range(63..64, if wrong.ends_with('0') { "1" } else { "0" });
        assert_eq!(t.role_of(&wrong), None);
        assert_eq!(t.role_of(""), None);
        assert_eq!(t.role_of(&t.controller[..32]), None);
    }

    fn mode(path: &Path) -> u32 {
        std::fs::symlink_metadata(path).unwrap().permissions().mode() & 0o777
    }

    #[test]
    fn each_role_file_holds_only_its_token_privately() {
        let dir = tempfile::tempdir().unwrap();
        let tokens_dir = dir.path().join("takes/tokens");
        let t = Tokens::generate().unwrap();
        t.write_dir(&tokens_dir).unwrap();
        assert_eq!(mode(&tokens_dir), 0o700);
        for role in Role::ALL {
            let file = role_file(&tokens_dir, role);
            assert_eq!(mode(&file), 0o600, "{}", file.display());
            let text = std::fs::read_to_string(&file).unwrap();
            assert!(text.contains(t.token(role)));
            for other in Role::ALL.into_iter().filter(|r| *r != role) {
                assert!(
                    !text.contains(t.token(other)),
                    "{} holds {}",
                    file.display(),
                    other.as_str()
                );
            }
            assert_eq!(read_role_token(&file, role).unwrap(), t.token(role));
            assert_eq!(read_role_token(&tokens_dir, role).unwrap(), t.token(role));
        }
        let names: Vec<_> =
            std::fs::read_dir(&tokens_dir).unwrap().flatten().map(|e| e.file_name()).collect();
        assert_eq!(names.len(), 3, "no temporary files left: {names:?}");
        let err = read_role_token(&role_file(&tokens_dir, Role::Actor), Role::Controller)
            .unwrap_err()
            .to_string();
        assert!(err.contains("actor"), "{err}");
        assert_eq!(Tokens::read_dir(&tokens_dir).unwrap(), t);
        // A world-readable file and directory are tightened by the next write.
        std::fs::set_permissions(&tokens_dir, std::fs::Permissions::from_mode(0o755)).unwrap();
        let actor = role_file(&tokens_dir, Role::Actor);
        std::fs::set_permissions(&actor, std::fs::Permissions::from_mode(0o644)).unwrap();
        let t2 = Tokens::generate().unwrap();
        t2.write_dir(&tokens_dir).unwrap();
        assert_eq!((mode(&tokens_dir), mode(&actor)), (0o700, 0o600));
        assert_eq!(Tokens::read_dir(&tokens_dir).unwrap(), t2);
    }

    #[test]
    fn a_legacy_combined_file_gives_only_the_asked_role() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tokens.json");
        std::fs::write(&path, r#"{"actor":"a1","controller":"c2","assistant":"s3"}"#).unwrap();
        assert_eq!(read_role_token(&path, Role::Controller).unwrap(), "c2");
        std::fs::write(&path, r#"{"actor":"a1"}"#).unwrap();
        assert!(read_role_token(&path, Role::Controller).is_err());
    }

    #[test]
    fn a_symlink_at_a_role_file_is_replaced_not_followed() {
        // issue 15 items 11 and 12: the tokens were written through a planted link
        let dir = tempfile::tempdir().unwrap();
        let tokens_dir = dir.path().join("tokens");
        std::fs::create_dir(&tokens_dir).unwrap();
        let victim = dir.path().join("victim.txt");
        std::fs::write(&victim, b"precious").unwrap();
        let path = role_file(&tokens_dir, Role::Controller);
        std::os::unix::fs::symlink(&victim, &path).unwrap();
        let t = Tokens::generate().unwrap();
        t.write_dir(&tokens_dir).unwrap();
        assert_eq!(std::fs::read(&victim).unwrap(), b"precious");
        assert!(!std::fs::symlink_metadata(&path).unwrap().file_type().is_symlink());
        assert_eq!(mode(&path), 0o600);
        assert_eq!(read_role_token(&path, Role::Controller).unwrap(), t.controller);
    }

    #[test]
    fn a_symlinked_tokens_directory_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let elsewhere = dir.path().join("elsewhere");
        std::fs::create_dir(&elsewhere).unwrap();
        let link = dir.path().join("tokens");
        std::os::unix::fs::symlink(&elsewhere, &link).unwrap();
        let err = Tokens::generate().unwrap().write_dir(&link).unwrap_err().to_string();
        assert!(err.contains("link"), "{err}");
        assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), 0);
    }

    #[test]
    fn token_from_header_or_query() {
        assert_eq!(presented_token(Some("Bearer abc"), None).as_deref(), Some("abc"));
        assert_eq!(presented_token(None, Some("x=1&token=def")).as_deref(), Some("def"));
        assert_eq!(presented_token(Some("Basic xyz"), None), None);
        assert_eq!(presented_token(None, Some("tok=1")), None);
        assert_eq!(presented_token(None, None), None);
    }
}
