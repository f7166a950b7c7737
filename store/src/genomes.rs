//! Genomes and populations: bodies in their compact form, compressed
//! against a parent (`codec`), and the ids SQLite gives them.

use super::*;

/// A generation's population as stored: the genome id of each slot, and
/// the genomes that may be new to the store (stored once; a genome already
/// there is left as it is).
#[derive(Debug, Clone, Copy)]
pub struct NewPopulation<'a> {
    pub hashes: &'a [GenomeId],
    pub genomes: &'a [NewGenome],
}

/// A genome that may be new to the store, with the parent it was bred from
/// (its body is then compressed against the parent's). Both are shared
/// with whoever holds them: the compact forms are made one genome at a
/// time as it is stored, so a close of a thousand grown genomes holds no
/// second copy of its generation.
#[derive(Debug, Clone)]
pub struct NewGenome {
    hash: GenomeId,
    genome: Arc<Genome>,
    parent: Option<(GenomeId, Arc<Genome>)>,
}

impl NewGenome {
    pub fn new(
        hash: &GenomeId,
        genome: Arc<Genome>,
        parent: Option<(&GenomeId, Arc<Genome>)>,
    ) -> NewGenome {
        NewGenome {
            hash: *hash,
            genome,
            parent: parent.map(|(h, g)| (*h, g)),
        }
    }
}

/// A genome's body as an earlier release stored it (its canonical JSON),
/// in the compact form, if that is exactly the same genome.
pub(crate) fn compact_checked(hash: GenomeId, json: &str) -> std::result::Result<Vec<u8>, String> {
    if evolution::json_hash(json) != hash {
        return Err("its JSON does not hash to its id".into());
    }
    let genome = Genome::from_json(json).map_err(|e| e.to_string())?;
    let body =
        codec::encode(&proto::genome_to_compact(&genome), None).map_err(|e| e.to_string())?;
    let back = codec::decode(&body, None).map_err(|e| e.to_string())?;
    let back = proto::genome_from_compact(&back).map_err(|e| e.to_string())?;
    if back.to_json() != json {
        return Err("its compact form reads back to another JSON".into());
    }
    Ok(body)
}

/// A genome's row, as [`load_genomes`] reads it.
#[derive(sqlx::FromRow)]
pub(crate) struct GenomeRecord {
    id: i64,
    hash: GenomeId,
    base: Option<i64>,
    /// JSON of an earlier release (not compacted yet).
    legacy: bool,
    body: Vec<u8>,
}

/// The genomes named, read with the bases they are compressed against (in
/// one query), each checked against its id: the hash of its JSON.
pub(crate) async fn load_genomes<'e, E>(
    executor: E,
    hashes: &[GenomeId],
) -> Result<std::collections::HashMap<GenomeId, Genome>>
where
    E: sqlx::Executor<'e, Database = sqlx::Sqlite>,
{
    use std::collections::HashMap;
    if hashes.is_empty() {
        return Ok(HashMap::new());
    }
    let mut q = sqlx::QueryBuilder::new(
        "WITH RECURSIVE wanted (id) AS (SELECT id FROM genomes WHERE hash IN (",
    );
    let mut list = q.separated(", ");
    for h in hashes {
        list.push_bind(*h);
    }
    q.push(
        ") UNION SELECT g.base FROM genomes g JOIN wanted w ON g.id = w.id WHERE g.base IS NOT NULL)
         SELECT g.id, g.hash, g.base, typeof(g.body) = 'text' AS legacy,
                CAST(g.body AS BLOB) AS body
         FROM genomes g JOIN wanted w ON w.id = g.id",
    );
    let rows: Vec<GenomeRecord> = q.build_query_as().fetch_all(executor).await?;
    let by_id: HashMap<i64, &GenomeRecord> = rows.iter().map(|r| (r.id, r)).collect();
    let mut compact: HashMap<i64, Vec<u8>> = HashMap::new();
    let mut out = HashMap::new();
    let named: std::collections::HashSet<&GenomeId> = hashes.iter().collect();
    for wanted in rows.iter().filter(|r| named.contains(&r.hash)) {
        // The chain down to a body that stands alone (or one decoded already).
        let mut chain = vec![wanted];
        while let Some(base) = chain.last().and_then(|r| r.base) {
            if compact.contains_key(&base) || chain.len() > codec::MAX_DEPTH as usize + 1 {
                break;
            }
            let row = by_id.get(&base).ok_or_else(|| {
                StoreError::corrupt(format!("genome {}", wanted.hash), "its base is missing")
            })?;
            chain.push(row);
        }
        for row in chain.into_iter().rev() {
            if compact.contains_key(&row.id) {
                continue;
            }
            let what = || format!("genome {}", row.hash);
            let bytes = if row.legacy {
                let json =
                    std::str::from_utf8(&row.body).map_err(|e| StoreError::corrupt(what(), e))?;
                let genome = Genome::from_json(json).map_err(|e| StoreError::corrupt(what(), e))?;
                proto::genome_to_compact(&genome)
            } else {
                let base = row.base.and_then(|b| compact.get(&b)).map(Vec::as_slice);
                codec::decode(&row.body, base).map_err(|e| StoreError::corrupt(what(), e))?
            };
            compact.insert(row.id, bytes);
        }
        let genome = proto::genome_from_compact(&compact[&wanted.id])
            .map_err(|e| StoreError::corrupt(format!("genome {}", wanted.hash), e))?;
        if genome_hash(&genome) != wanted.hash {
            return Err(StoreError::corrupt(
                format!("genome {}", wanted.hash),
                "it reads back as another genome",
            ));
        }
        out.insert(wanted.hash, genome);
    }
    Ok(out)
}

pub(crate) async fn insert_population(
    tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>,
    run: RunId,
    generation: u32,
    population: &NewPopulation<'_>,
) -> Result<()> {
    // Multi-row statements: each statement is a round trip to SQLite's
    // connection thread, so one per table, not one per row.
    if !population.genomes.is_empty() {
        let parents: Vec<GenomeId> = population
            .genomes
            .iter()
            .filter_map(|g| g.parent.as_ref().map(|(hash, _)| *hash))
            .collect();
        let mut bases = std::collections::HashMap::new();
        if !parents.is_empty() {
            let mut q =
                sqlx::QueryBuilder::new("SELECT hash, id, depth FROM genomes WHERE hash IN (");
            let mut list = q.separated(", ");
            for h in &parents {
                list.push_bind(*h);
            }
            q.push(")");
            #[derive(sqlx::FromRow)]
            struct Base {
                hash: GenomeId,
                id: i64,
                depth: i64,
            }
            let rows: Vec<Base> = q.build_query_as().fetch_all(&mut **tx).await?;
            bases.extend(rows.into_iter().map(|b| (b.hash, (b.id, b.depth))));
        }
        let mut rows = Vec::with_capacity(population.genomes.len());
        let mut encoder =
            codec::Encoder::new().map_err(|e| StoreError::corrupt("a genome encoder", e))?;
        for g in population.genomes {
            let base = g.parent.as_ref().and_then(|(hash, parent)| {
                let &(id, depth) = bases.get(hash)?;
                (depth < i64::from(codec::MAX_DEPTH)).then_some((id, depth + 1, parent))
            });
            let fail = |e| StoreError::corrupt(format!("genome {}", g.hash), e);
            let compact = proto::genome_to_compact(&g.genome);
            let (body, base, depth) = match base {
                Some((id, depth, parent)) => (
                    encoder
                        .encode(&compact, Some(&proto::genome_to_compact(parent)))
                        .map_err(fail)?,
                    Some(id),
                    depth,
                ),
                None => (encoder.encode(&compact, None).map_err(fail)?, None, 0),
            };
            rows.push((g.hash, body, base, depth));
        }
        let mut genomes =
            sqlx::QueryBuilder::new("INSERT OR IGNORE INTO genomes (hash, body, base, depth) ");
        genomes.push_values(rows, |mut b, (hash, body, base, depth)| {
            b.push_bind(hash)
                .push_bind(body)
                .push_bind(base)
                .push_bind(depth);
        });
        genomes.build().execute(&mut **tx).await?;
    }
    let ids = genome_ids(tx, population.hashes.to_vec()).await?;
    let mut slots =
        sqlx::QueryBuilder::new("INSERT INTO population (run_id, generation, slot, genome) ");
    let mut rows = Vec::with_capacity(population.hashes.len());
    for (slot, hash) in population.hashes.iter().enumerate() {
        rows.push((slot as i64, genome_id(&ids, hash)?));
    }
    slots.push_values(rows, |mut b, (slot, genome)| {
        b.push_bind(run)
            .push_bind(generation)
            .push_bind(slot)
            .push_bind(genome);
    });
    slots.build().execute(&mut **tx).await?;
    Ok(())
}

/// The integer ids of stored genomes, by hash, in one query. (One
/// statement with a sub-select a row opens a cursor per sub-select, and
/// SQLite's cost of opening one grows with those already open: thousands
/// of them made a generation's close quadratic.)
pub(crate) async fn genome_ids(
    tx: &mut sqlx::SqliteConnection,
    mut wanted: Vec<GenomeId>,
) -> Result<std::collections::HashMap<GenomeId, i64>> {
    wanted.sort_unstable();
    wanted.dedup();
    let mut ids = std::collections::HashMap::with_capacity(wanted.len());
    // Within SQLite's limit of bound parameters, in lengths prepared once.
    for chunk in crate::batches(&wanted, 8192) {
        let mut q = sqlx::QueryBuilder::new("SELECT hash, id FROM genomes WHERE hash IN (");
        let mut list = q.separated(", ");
        for h in chunk {
            list.push_bind(*h);
        }
        q.push(")");
        #[derive(sqlx::FromRow)]
        struct Known {
            hash: GenomeId,
            id: i64,
        }
        let rows: Vec<Known> = q.build_query_as().fetch_all(&mut *tx).await?;
        ids.extend(rows.into_iter().map(|k| (k.hash, k.id)));
    }
    Ok(ids)
}

pub(crate) fn genome_id(
    ids: &std::collections::HashMap<GenomeId, i64>,
    hash: &GenomeId,
) -> Result<i64> {
    ids.get(hash)
        .copied()
        .ok_or_else(|| StoreError::corrupt(format!("genome {hash}"), "it is not stored"))
}

impl Store {
    /// The genomes named (by id, their hash), those that exist.
    pub async fn genomes(&self, ids: &[GenomeId]) -> Result<Vec<(GenomeId, Genome)>> {
        let mut found = load_genomes(&self.pool, ids).await?;
        Ok(ids
            .iter()
            .filter_map(|h| found.remove(h).map(|g| (*h, g)))
            .collect())
    }

    /// The population of a generation, in slot order; a genome in several
    /// slots is one shared genome.
    pub async fn population(
        &self,
        run: RunId,
        generation: u32,
    ) -> Result<Vec<(GenomeId, Arc<Genome>)>> {
        let hashes: Vec<GenomeId> = sqlx::query_scalar(
            "SELECT g.hash FROM population p JOIN genomes g ON g.id = p.genome
             WHERE p.run_id = ? AND p.generation = ? ORDER BY p.slot",
        )
        .bind(run)
        .bind(generation)
        .fetch_all(&self.pool)
        .await?;
        let found: std::collections::HashMap<GenomeId, Arc<Genome>> =
            load_genomes(&self.pool, &hashes)
                .await?
                .into_iter()
                .map(|(h, g)| (h, Arc::new(g)))
                .collect();
        hashes
            .iter()
            .map(|h| {
                let genome = found
                    .get(h)
                    .cloned()
                    .ok_or_else(|| StoreError::corrupt(format!("genome {h}"), "it is missing"))?;
                Ok((*h, genome))
            })
            .collect()
    }

    /// Stores a genome a user imported (idempotent: the id is its content
    /// hash); deleting runs never deletes it.
    pub async fn put_genome(&self, genome: &Genome) -> Result<GenomeId> {
        let hash = genome_hash(genome);
        let body = codec::encode(&proto::genome_to_compact(genome), None)
            .map_err(|e| StoreError::corrupt(format!("genome {hash}"), e))?;
        sqlx::query(
            "INSERT INTO genomes (hash, body, imported) VALUES (?, ?, 1)
             ON CONFLICT (hash) DO UPDATE SET imported = 1",
        )
        .bind(hash)
        .bind(body)
        .execute(&self.writer)
        .instrument(crate::transaction_span("store put_genome"))
        .await?;
        Ok(hash)
    }

    /// One genome, by its id.
    pub async fn genome(&self, id: &GenomeId) -> Result<Option<Genome>> {
        Ok(load_genomes(&self.pool, &[*id]).await?.remove(id))
    }

    /// Rewrites the genomes an earlier release stored as `evoctf-genome/1`
    /// JSON in the compact form, in batches, each checked before it
    /// replaces its JSON: the JSON must hash to the genome's id, and the
    /// compact form must read back to exactly that JSON. A genome that
    /// fails either check keeps its JSON (and is reported). Returns how many
    /// were rewritten.
    pub async fn compact_genomes(&self) -> Result<u64> {
        let mut done = 0;
        // The last id read: a genome kept as JSON is not read again.
        let mut after = 0_i64;
        loop {
            #[derive(sqlx::FromRow)]
            struct AsJson {
                id: i64,
                hash: GenomeId,
                body: String,
            }
            let rows: Vec<AsJson> = sqlx::query_as(
                "SELECT id, hash, body FROM genomes
                 WHERE typeof(body) = 'text' AND id > ? ORDER BY id LIMIT 256",
            )
            .bind(after)
            .fetch_all(&self.pool)
            .await?;
            let Some(last) = rows.last().map(|r| r.id) else {
                break;
            };
            let mut bodies = Vec::with_capacity(rows.len());
            for AsJson { id, hash, body } in rows {
                match compact_checked(hash, &body) {
                    Ok(body) => bodies.push((id, body)),
                    Err(why) => {
                        tracing::warn!(genome = %hash, %why, "genome kept as JSON: its compact form would not be the same genome");
                    }
                }
            }
            let (mut tx, _span) = self.write("store compact_genomes").await?;
            for (id, body) in &bodies {
                sqlx::query("UPDATE genomes SET body = ? WHERE id = ?")
                    .bind(body)
                    .bind(id)
                    .execute(&mut *tx)
                    .await?;
            }
            tx.commit().await?;
            done += bodies.len() as u64;
            after = last;
        }
        Ok(done)
    }
}
