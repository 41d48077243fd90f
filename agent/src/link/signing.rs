//! MAVLink 2 message signing: the key file and the link's signing policy.

use std::path::Path;

use super::base::LinkError;

/// A MAVLink 2 signing key: 32 bytes, from a file holding 64 hex digits (pymavlink and
/// MAVProxy print keys that way) or the 32 raw bytes.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey(pub [u8; 32]);

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SigningKey(..)")
    }
}

impl SigningKey {
    pub fn load(path: &Path) -> Result<Self, LinkError> {
        let err = |reason: String| LinkError::Key {
            path: path.display().to_string(),
            reason,
        };
        let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
        if bytes.len() == 32 {
            let mut k = [0u8; 32];
            k.copy_from_slice(&bytes);
            return Ok(SigningKey(k));
        }
        let text = String::from_utf8_lossy(&bytes);
        let hex = text.trim();
        if hex.len() != 64 || !hex.chars().all(|c| c.is_ascii_hexdigit()) {
            return Err(err(format!(
                "expected 64 hex digits or 32 raw bytes, found {} bytes",
                bytes.len()
            )));
        }
        let mut k = [0u8; 32];
        for (i, b) in k.iter_mut().enumerate() {
            *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|e| err(e.to_string()))?;
        }
        Ok(SigningKey(k))
    }

    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// Signing on a link: outgoing frames are signed with `link_id`; incoming frames must be signed
/// with the same key unless `allow_unsigned`.
#[derive(Debug, Clone)]
pub struct Signing {
    pub key: SigningKey,
    pub link_id: u8,
    pub allow_unsigned: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_load_from_hex_or_raw_and_bad_files_are_named() {
        let dir = tempfile::tempdir().expect("tmp");
        let hex = dir.path().join("k.hex");
        std::fs::write(&hex, format!("{}\n", "ab".repeat(32))).expect("write");
        assert_eq!(SigningKey::load(&hex).expect("hex").0, [0xab; 32]);
        let raw = dir.path().join("k.bin");
        std::fs::write(&raw, [7u8; 32]).expect("write");
        assert_eq!(SigningKey::load(&raw).expect("raw").0, [7; 32]);
        let bad = dir.path().join("bad.key");
        std::fs::write(&bad, "not a key").expect("write");
        let e = SigningKey::load(&bad).expect_err("bad").to_string();
        assert!(e.contains("bad.key") && e.contains("64 hex digits"), "{e}");
    }
}
