//! Console authentication: one random token per role, generated when the daemon starts,
//! written to a file only the owner can read (mode 0600), and checked in constant time at the
//! WebSocket upgrade (`Authorization: Bearer <token>` header, or `?token=` for browsers).

use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::Path;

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

/// The tokens of the three roles, as stored in `tokens.json`.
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

    /// Writes the tokens as JSON to `path`, readable and writable by the owner only (0600),
    /// atomically: a new file beside it (created exclusively, never through a link), fsynced,
    /// then renamed over `path`. A symbolic link at `path` is replaced, not followed, so no
    /// other file can be made to receive the tokens.
    pub fn write_file(&self, path: &Path) -> Result<(), AuthError> {
        let io = |source| AuthError::Io { file: path.display().to_string(), source };
        if let Some(parent) = path.parent()
            && !parent.as_os_str().is_empty()
        {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| io(std::io::Error::other(e.to_string())))?;
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
        let _ = std::fs::remove_file(&tmp);
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&tmp)
            .map_err(io)?;
        file.set_permissions(std::fs::Permissions::from_mode(0o600)).map_err(io)?;
        file.write_all(text.as_bytes()).map_err(io)?;
        file.sync_all().map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)?;
        Ok(())
    }

    /// Reads a tokens file written by [`Tokens::write_file`] (for consoles and tests).
    pub fn read_file(path: &Path) -> Result<Tokens, AuthError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| AuthError::Read { file: file.clone(), message: e.to_string() })?;
        serde_json::from_str(&text).map_err(|e| AuthError::Read {
            file,
            message: format!("expected {{actor, controller, assistant}}: {e}"),
        })
    }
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

    #[test]
    fn file_is_private_and_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/tokens.json");
        let t = Tokens::generate().unwrap();
        t.write_file(&path).unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(Tokens::read_file(&path).unwrap(), t);
        // An existing, world-readable file is tightened.
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        t.write_file(&path).unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
    }

    #[test]
    fn a_symlink_at_the_path_is_replaced_not_followed() {
        // issue 15 item 12: the tokens were written through a planted link into its target
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim.txt");
        std::fs::write(&victim, b"precious").unwrap();
        let path = dir.path().join("tokens.json");
        std::os::unix::fs::symlink(&victim, &path).unwrap();
        let t = Tokens::generate().unwrap();
        t.write_file(&path).unwrap();
        assert_eq!(std::fs::read(&victim).unwrap(), b"precious");
        assert!(!std::fs::symlink_metadata(&path).unwrap().file_type().is_symlink());
        assert_eq!(std::fs::metadata(&path).unwrap().permissions().mode() & 0o777, 0o600);
        assert_eq!(Tokens::read_file(&path).unwrap(), t);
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
