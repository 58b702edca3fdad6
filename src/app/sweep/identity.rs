//! A job's identity: a hash of what decides its result (the effective
//! scene text and every file it reads, the pattern file a dress job reads,
//! the command line, and the binary), so a rerun into the same folder runs only the jobs without
//! a row, and a changed scene or binary is a new job, never a stale row.

use super::jobs::Job;
use super::spec::SweepCommand;
use super::SweepError;
use sha2::{Digest, Sha256};
use std::path::Path;

/// The binary a sweep runs its jobs with: its version (with the commit it
/// was built from) and a hash of its bytes, since a build from an
/// uncommitted tree carries its parent's commit.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BinaryVersion(pub String);

impl BinaryVersion {
    pub fn of(binary: &Path) -> Result<Self, SweepError> {
        let bytes = std::fs::read(binary).map_err(|e| SweepError::io(binary, format!("cannot read the binary to name its version: {e}")))?;
        Ok(Self(format!("{} {}", env!("CLOTHBENCH_VERSION"), &hex(&Sha256::digest(&bytes))[..16])))
    }
}

/// Identities of a sweep's jobs under one binary; each file a scene reads
/// is hashed once, however many jobs read it (a body mesh of megabytes).
pub struct Identities {
    binary: BinaryVersion,
    files: std::collections::HashMap<std::path::PathBuf, String>,
}

impl Identities {
    pub fn new(binary: BinaryVersion) -> Self {
        Self { binary, files: Default::default() }
    }

    /// Job `job`'s identity: 16 hex digits.
    pub fn job_id(&mut self, job: &Job) -> String {
        let mut h = Sha256::new();
        let mut field = |name: &str, bytes: &[u8]| {
            // Length-prefixed, so no two different inputs read the same.
            h.update(name.as_bytes());
            h.update((bytes.len() as u64).to_le_bytes());
            h.update(bytes);
        };
        field("binary", self.binary.0.as_bytes());
        field("technique", job.technique.as_bytes());
        // The command line without the recording's path (where it is filed is not what it computes).
        field("args", job.args(None).join("\u{1f}").as_bytes());
        match job.effective_scene() {
            Ok(scene) => {
                field("scene", scene.text.as_bytes());
                // A body, motion or pattern file changed beside an unchanged scene is a new job too.
                for f in scene.input_files() {
                    let digest = self.files.entry(f.clone()).or_insert_with(|| hex(&Sha256::digest(std::fs::read(&f).unwrap_or_default())));
                    field(&f.display().to_string(), digest.as_bytes());
                }
            }
            // A scene that does not load (a bad pattern in a dress sweep): its error is its result.
            Err(e) => field("scene error", e.to_string().as_bytes()),
        }
        if job.command == SweepCommand::Dress {
            field("pattern", &std::fs::read(&job.scene).unwrap_or_default());
        }
        hex(&h.finalize())[..16].to_string()
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
