//! The `purpose` column: which kind of game a row of `games` is, as the
//! store codes it. The codes are in every database and its partial
//! indexes (and the migrations), so they never change; they are the
//! store's alone (the domain's [`GameKind`] knows nothing of them).

use dispatch::GameKind;

/// A kind's code in the `purpose` column, as a literal:
/// `purpose!(tournament)`, `purpose!(replay)`, `purpose!(absolute)`,
/// `purpose!(evaluation)`. The one definition of the codes: [`code`] reads
/// it, and the store writes its SQL with it (`concat!("… purpose = ",
/// purpose!(tournament))`) — a literal, not a bound parameter, because
/// SQLite serves a query from a partial index (`WHERE purpose = 0`) only
/// when the query names that literal.
#[macro_export]
macro_rules! purpose {
    (tournament) => {
        0
    };
    (replay) => {
        1
    };
    (absolute) => {
        2
    };
    (evaluation) => {
        3
    };
}

/// The `purpose` code of `kind` (a small integer costs a tournament row
/// nothing beside the column's header byte).
pub fn code(kind: GameKind) -> i64 {
    match kind {
        GameKind::Tournament => purpose!(tournament),
        GameKind::Replay => purpose!(replay),
        GameKind::Absolute => purpose!(absolute),
        GameKind::Evaluation => purpose!(evaluation),
    }
}

/// The kind a `purpose` code names.
pub fn kind(code: i64) -> Option<GameKind> {
    GameKind::ALL.into_iter().find(|k| self::code(*k) == code)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_has_its_own_code_and_reads_back_from_it() {
        // The codes the store writes since the games became one table.
        assert_eq!(GameKind::ALL.map(code), [0, 1, 2, 3]);
        for k in GameKind::ALL {
            assert_eq!(kind(code(k)), Some(k));
        }
        assert_eq!(kind(4), None);
        assert_eq!(kind(-1), None);
        // The literal the SQL is written with is the code.
        assert_eq!(
            concat!("purpose = ", purpose!(absolute)),
            format!("purpose = {}", code(GameKind::Absolute))
        );
    }
}
