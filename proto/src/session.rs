//! Protocol 4's messages in domain terms: a game setup (what the games of
//! one run's generation share), a game (ids and digests, no strings), and
//! genomes cut into chunks and put together again. The one place these wire
//! types convert to and from the domain's.

use crate::{WireError, invalid, v1};
use arena::{GameConfig, WorldSpec};
use neural::Genome;

/// A genome's id on the wire of protocol 4: the SHA-256 of its canonical
/// JSON, 32 bytes.
pub type Digest = [u8; 32];

/// Most bytes of a genome one chunk carries: acknowledgements and
/// cancellations wait behind at most one chunk, not behind a whole genome
/// of the neuron limit (megabytes).
pub const CHUNK_BYTES: usize = 64 * 1024;

impl v1::GameSetup {
    /// The setup of games in `world` under `config`, numbered `id` in its
    /// session.
    pub fn describe(id: u32, world: &WorldSpec, config: &GameConfig) -> v1::GameSetup {
        let crate::WireGame {
            robots_per_team,
            sensor_sectors,
            max_ticks,
            field_of_view,
            sensor_range,
            placement,
            home_min,
            home_radius,
            engine,
        } = crate::WireGame::of(config);
        v1::GameSetup {
            id,
            world: crate::world_to_wire(world),
            robots_per_team,
            sensor_sectors,
            max_ticks,
            field_of_view,
            sensor_range,
            placement,
            home_min,
            home_radius,
            engine,
        }
    }

    /// What tells two setups apart: the encoded setup without its id (the
    /// same bytes for the same world and game).
    pub fn key(world: &WorldSpec, config: &GameConfig) -> Vec<u8> {
        use prost::Message;
        v1::GameSetup::describe(0, world, config).encode_to_vec()
    }

    /// The world and the game configuration, validated.
    pub fn to_domain(&self) -> Result<(WorldSpec, GameConfig), WireError> {
        let world = crate::world_from_wire(&self.world)?;
        let config = crate::game_config_of(crate::WireGame {
            robots_per_team: self.robots_per_team,
            sensor_sectors: self.sensor_sectors,
            max_ticks: self.max_ticks,
            field_of_view: self.field_of_view,
            sensor_range: self.sensor_range,
            placement: self.placement,
            home_min: self.home_min,
            home_radius: self.home_radius,
            engine: self.engine,
        })?;
        Ok((world, config))
    }
}

/// One game of protocol 4 in domain terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionGame {
    pub id: i64,
    /// Its setup's id in the session.
    pub setup: u32,
    /// The players' genomes (`None`: the knowledge-based controller).
    pub red: Option<Digest>,
    pub green: Option<Digest>,
    pub seed: u64,
    /// Record a replay with this robot's sensor readings.
    pub replay_of: Option<u32>,
}

impl From<&SessionGame> for v1::Game {
    fn from(g: &SessionGame) -> v1::Game {
        let side = |d: &Option<Digest>| d.map(|d| d.to_vec()).unwrap_or_default();
        v1::Game {
            id: g.id,
            setup: g.setup,
            red: side(&g.red),
            green: side(&g.green),
            seed: g.seed,
            record_replay: g.replay_of.is_some(),
            sensor_robot: g.replay_of.unwrap_or(0),
        }
    }
}

impl v1::Game {
    /// The game, its digests checked (32 bytes, or none for KB).
    pub fn to_domain(&self) -> Result<SessionGame, WireError> {
        Ok(SessionGame {
            id: self.id,
            setup: self.setup,
            red: player(&self.red, "red")?,
            green: player(&self.green, "green")?,
            seed: self.seed,
            replay_of: self.record_replay.then_some(self.sensor_robot),
        })
    }
}

/// A player on the wire: a digest, or nothing for KB.
fn player(bytes: &[u8], field: &'static str) -> Result<Option<Digest>, WireError> {
    if bytes.is_empty() {
        return Ok(None);
    }
    digest(bytes, field).map(Some)
}

/// 32 bytes as a digest.
pub fn digest(bytes: &[u8], field: &'static str) -> Result<Digest, WireError> {
    bytes.try_into().map_err(|_| {
        invalid(
            field,
            format!("a genome id is 32 bytes (a SHA-256), found {}", bytes.len()),
        )
    })
}

/// The bytes a genome takes in a worker's cache as protocol 4 counts them:
/// its encoded `Genome` message.
pub fn cached_bytes(genome: &Genome) -> usize {
    use prost::Message;
    v1::Genome::from(genome).encoded_len()
}

/// A genome as protocol 4 carries it: its encoded `Genome` message (made
/// once, pushed to every worker that needs it).
pub fn encode_genome(genome: &Genome) -> Vec<u8> {
    use prost::Message;
    v1::Genome::from(genome).encode_to_vec()
}

/// `genome` (of id `digest`) in chunks of at most [`CHUNK_BYTES`], the
/// first naming the genomes the worker drops first (`evict`).
pub fn genome_chunks(digest: &Digest, genome: &Genome, evict: &[Digest]) -> Vec<v1::GenomeChunk> {
    chunks_of(digest, &encode_genome(genome), evict)
}

/// An encoded genome ([`encode_genome`]) in chunks of at most
/// [`CHUNK_BYTES`], the first naming the genomes to drop first.
pub fn chunks_of(digest: &Digest, bytes: &[u8], evict: &[Digest]) -> Vec<v1::GenomeChunk> {
    let pieces: Vec<&[u8]> = if bytes.is_empty() {
        vec![bytes]
    } else {
        bytes.chunks(CHUNK_BYTES).collect()
    };
    let count = pieces.len() as u32;
    pieces
        .into_iter()
        .enumerate()
        .map(|(i, data)| v1::GenomeChunk {
            digest: digest.to_vec(),
            index: i as u32,
            count,
            data: data.to_vec(),
            evict: if i == 0 {
                evict.iter().map(|d| d.to_vec()).collect()
            } else {
                Vec::new()
            },
        })
        .collect()
}

/// A genome put together from its chunks, with the genomes its first chunk
/// said to drop.
#[derive(Debug, Clone, PartialEq)]
pub struct Assembled {
    pub digest: Digest,
    pub genome: Genome,
    pub evict: Vec<Digest>,
}

/// Puts genomes together from their chunks. The coordinator sends a
/// genome's chunks one after the other, so one is in the making at a time.
#[derive(Debug, Default)]
pub struct Assembler {
    making: Option<Making>,
}

#[derive(Debug)]
struct Making {
    digest: Digest,
    count: u32,
    next: u32,
    bytes: Vec<u8>,
    evict: Vec<Digest>,
}

/// The most bytes a genome's message may take (a genome at the neuron
/// limit, dense, with room): a chunk count past it is refused before any
/// memory is taken.
const MAX_GENOME_MESSAGE: usize = crate::MAX_MESSAGE_BYTES;

impl Assembler {
    /// Takes the next chunk; the genome once its last chunk is in, checked
    /// (every rule of a genome, and its chunks in order).
    pub fn add(&mut self, chunk: v1::GenomeChunk) -> Result<Option<Assembled>, WireError> {
        let digest = digest(&chunk.digest, "genome.digest")?;
        if chunk.count == 0 || chunk.count as usize > MAX_GENOME_MESSAGE.div_ceil(CHUNK_BYTES) {
            return Err(invalid(
                "genome.count",
                format!("{} is not a genome's number of chunks", chunk.count),
            ));
        }
        if chunk.data.len() > CHUNK_BYTES {
            return Err(invalid(
                "genome.data",
                format!(
                    "a chunk of {} bytes is over {CHUNK_BYTES}",
                    chunk.data.len()
                ),
            ));
        }
        let making = match self.making.take() {
            None if chunk.index == 0 => Making {
                digest,
                count: chunk.count,
                next: 0,
                bytes: Vec::new(),
                evict: chunk
                    .evict
                    .iter()
                    .map(|d| self::digest(d, "genome.evict"))
                    .collect::<Result<_, _>>()?,
            },
            None => {
                return Err(invalid(
                    "genome.index",
                    format!("chunk {} of a genome whose first did not come", chunk.index),
                ));
            }
            Some(m) if m.digest == digest && m.count == chunk.count && m.next == chunk.index => m,
            Some(_) => {
                return Err(invalid(
                    "genome",
                    "a genome's chunk out of order, or another genome's before it ended",
                ));
            }
        };
        let mut making = making;
        making.bytes.extend_from_slice(&chunk.data);
        making.next += 1;
        if making.next < making.count {
            self.making = Some(making);
            return Ok(None);
        }
        use prost::Message;
        let genome = v1::Genome::decode(&making.bytes[..])
            .map_err(|e| invalid("genome", format!("not a genome: {e}")))?
            .to_genome()?;
        Ok(Some(Assembled {
            digest: making.digest,
            genome,
            evict: making.evict,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arena::PlacementRule;
    use rand::SeedableRng;

    fn genome(hidden: usize) -> Genome {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(hidden as u64);
        let init = neural::InitConfig {
            hidden_min: hidden,
            hidden_max: hidden,
            density: 0.5,
            ..neural::InitConfig::default()
        };
        neural::random_genome(150, 2, &init, &mut rng).unwrap()
    }

    #[test]
    fn a_genome_travels_in_chunks_and_comes_back_as_it_was() {
        let big = genome(200);
        let small = genome(1);
        let (a, b) = ([1u8; 32], [2u8; 32]);
        let chunks = genome_chunks(&a, &big, &[b]);
        assert!(
            chunks.len() > 1,
            "{} bytes in one chunk",
            cached_bytes(&big)
        );
        assert!(chunks.iter().all(|c| c.data.len() <= CHUNK_BYTES));
        let mut asm = Assembler::default();
        let mut got = None;
        for c in chunks {
            assert!(got.is_none(), "the genome came before its last chunk");
            got = asm.add(c).unwrap();
        }
        let got = got.expect("the genome after its last chunk");
        assert_eq!(got.genome, big);
        assert_eq!((got.digest, got.evict), (a, vec![b]));
        // One chunk for a small one; the assembler is ready for the next.
        let mut one = genome_chunks(&b, &small, &[]);
        assert_eq!(one.len(), 1);
        assert_eq!(asm.add(one.remove(0)).unwrap().unwrap().genome, small);
    }

    #[test]
    fn chunks_out_of_order_or_of_another_genome_are_refused() {
        let big = genome(200);
        let chunks = genome_chunks(&[1; 32], &big, &[]);
        let mut asm = Assembler::default();
        assert!(
            asm.add(chunks[1].clone()).is_err(),
            "a second before a first"
        );
        let mut asm = Assembler::default();
        asm.add(chunks[0].clone()).unwrap();
        let other = genome_chunks(&[2; 32], &genome(1), &[]);
        assert!(
            asm.add(other[0].clone()).is_err(),
            "another genome within one"
        );
        let mut bad = chunks[0].clone();
        bad.digest = vec![1; 31];
        assert!(
            Assembler::default().add(bad).is_err(),
            "a digest of 31 bytes"
        );
        let mut bad = chunks[0].clone();
        bad.count = u32::MAX;
        assert!(
            Assembler::default().add(bad).is_err(),
            "a count past the bound"
        );
    }

    /// `GameBatch` as the coordinator of the commit before traces wrote it
    /// and its workers read it (no `traceparent`).
    #[derive(Clone, PartialEq, prost::Message)]
    struct GameBatchBefore {
        #[prost(message, repeated, tag = "1")]
        games: Vec<v1::Game>,
    }

    #[test]
    fn a_traced_batch_reads_as_before_to_a_worker_without_traces_and_back() {
        use prost::Message;
        let games = vec![v1::Game {
            id: 7,
            setup: 1,
            seed: 3,
            ..v1::Game::default()
        }];
        let traced = v1::GameBatch {
            games: games.clone(),
            traceparent: "00-0af7651916cd43dd8448eb211c80319c-b7ad6b7169203331-01".into(),
        };
        // A worker that knows no traceparent skips it, and plays the games.
        let before = GameBatchBefore::decode(&traced.encode_to_vec()[..]).unwrap();
        assert_eq!(before.games, games);
        // A coordinator that sends none: this worker reads no parent.
        let read = v1::GameBatch::decode(
            &GameBatchBefore {
                games: games.clone(),
            }
            .encode_to_vec()[..],
        )
        .unwrap();
        assert_eq!((read.games, read.traceparent.as_str()), (games, ""));
    }

    #[test]
    fn a_setup_and_a_game_read_back_as_they_were_written() {
        let world = WorldSpec::Named("fig6".into());
        let config = GameConfig {
            placement: PlacementRule::Home,
            engine: arena::Engine::V2,
            ..GameConfig::default()
        };
        let setup = v1::GameSetup::describe(3, &world, &config);
        assert_eq!(setup.to_domain().unwrap(), (world, config));
        let game = SessionGame {
            id: 12,
            setup: 3,
            red: Some([7; 32]),
            green: None,
            seed: u64::MAX,
            replay_of: Some(2),
        };
        assert_eq!(v1::Game::from(&game).to_domain().unwrap(), game);
        let mut wrong = v1::Game::from(&game);
        wrong.red = vec![7; 5];
        assert!(wrong.to_domain().is_err());
    }
}
