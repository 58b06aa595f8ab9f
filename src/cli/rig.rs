//! `codewheel rig`: rig files.

use super::refuse_overwrite;
use anyhow::Result;
use clap::Subcommand;
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum RigCommand {
    /// Rewrites a rig made before codewheel 0.2 for the tag frame of AprilTag's own images.
    ///
    /// Before 0.2 the tag frame was turned by 180 degrees about z against the
    /// printed tag (x to the printed left, y to the printed bottom). The
    /// same wheels in today's frame have x -> -x and y -> -y in `center`,
    /// `axle` and `up`, and a `body` box mirrored the same way. Every other
    /// field is kept as it was.
    ///
    /// Example: codewheel rig convert-frame old-rig.json --out rig.json
    ConvertFrame {
        /// The rig written for the old frame (JSON, or YAML by extension).
        input: PathBuf,
        /// Where to write the converted rig (JSON, or YAML by extension); not the input.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Runs a rig subcommand.
pub fn run(command: RigCommand) -> Result<()> {
    match command {
        RigCommand::ConvertFrame { input, out } => {
            refuse_overwrite(&[&input], &[&out])?;
            codewheel::rig::convert_old_tag_frame(&input, &out)?;
            outln!("wrote {} (the wheels of {} in the tag frame of AprilTag's own images)", out.display(), input.display());
            Ok(())
        }
    }
}
