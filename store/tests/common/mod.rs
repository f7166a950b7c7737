//! What the store's tests share.

use std::path::Path;

/// Runs `statements` on the database file `db` over a connection of their
/// own, outside the store (a state an earlier process or a test's past left
/// behind). The store must not hold the file open meanwhile.
pub async fn raw_sql(db: &Path, statements: &[&str]) {
    use sqlx::{ConnectOptions, Connection};
    let mut c = sqlx::sqlite::SqliteConnectOptions::new()
        .filename(db)
        .connect()
        .await
        .unwrap();
    for sql in statements {
        sqlx::query(sqlx::AssertSqlSafe(*sql))
            .execute(&mut c)
            .await
            .unwrap();
    }
    c.close().await.unwrap();
}
