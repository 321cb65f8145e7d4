//! `lightcuts studio SCENE [--cache DIR] [--port N] [--bind ADDR]`: the
//! interactive studio (crate `lightcuts-studio`) on a local web server.

use anyhow::{Context, Result};
use clap::Args;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;

/// `lightcuts studio`'s flags.
#[derive(Debug, Args)]
pub struct StudioArgs {
    /// Scene file, or builtin:cornell-sockets / builtin:cornell-box.
    pub scene: PathBuf,
    /// Precomputed MDLC cache directory: DIR/precomputed.lcpc is rendered from when it fits
    /// the view, and "precompute this view" writes it [default: a temporary directory]
    #[arg(long, value_name = "DIR")]
    pub cache: Option<PathBuf>,
    /// TCP port; 0 picks a free one.
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    /// Address to listen on. Anything but loopback exposes the studio to the network
    /// (it has no authentication) and prints a warning.
    #[arg(long, default_value_t = IpAddr::V4(Ipv4Addr::LOCALHOST))]
    pub bind: IpAddr,
    /// Image width [default: scene]
    #[arg(long, requires = "height", value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub width: Option<u32>,
    /// Image height [default: scene]
    #[arg(long, requires = "width", value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub height: Option<u32>,
    /// Render threads [default: one per core]
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024))]
    pub threads: Option<u16>,
    /// Load the scene even when textures, environment images or MTL libraries it names are
    /// missing or unreadable (warnings; plain colours instead).
    #[arg(long)]
    pub allow_missing_assets: bool,
}

/// Run the studio until interrupted; the first line on stdout is `studio: http://ADDR:PORT/`.
pub fn run(args: &StudioArgs) -> Result<()> {
    if !args.bind.is_loopback() {
        eprintln!(
            "lightcuts: warning: the studio listens on {} and has no authentication: anyone who can reach it can use it",
            args.bind
        );
    }
    let mut config = lightcuts_studio::Config::new(&args.scene);
    config.cache_dir = args.cache.clone();
    config.threads = args.threads.map(usize::from);
    config.size = args.width.zip(args.height);
    config.load.allow_missing_assets = args.allow_missing_assets;
    lightcuts_studio::run_blocking(config, SocketAddr::new(args.bind, args.port))
        .with_context(|| format!("studio for {}", args.scene.display()))
}
