//! `holdfast simulate` and `holdfast lqr`.

#[derive(Debug, clap::Args)]
pub struct SimulateArgs {}

#[derive(Debug, clap::Args)]
pub struct LqrArgs {}

pub fn run(_args: SimulateArgs) -> anyhow::Result<()> {
    anyhow::bail!("not built yet")
}

pub fn lqr(_args: LqrArgs) -> anyhow::Result<()> {
    anyhow::bail!("not built yet")
}
