// A small CSV reader for run recordings (`GET /api/v1/runs/{id}/telemetry.csv`).

/** A parsed numeric table: header names (without units), each column's unit ('' when the
 * header gives none) and one column array per header. */
export interface Table {
  header: string[];
  units: string[];
  columns: number[][];
}

/** A header cell split into its name and unit: `r1_v [m/s]` → `['r1_v', 'm/s']`. */
export function splitUnit(cell: string): [string, string] {
  const m = /^(.*?)\s*\[([^\]]*)\]$/.exec(cell.trim());
  return m ? [m[1] as string, m[2] as string] : [cell.trim(), ''];
}

/** Parses comma-separated numeric data with a header row; non-numbers become NaN. */
export function parseCsv(text: string): Table {
  const lines = text.split(/\r?\n/).filter((l) => l.trim() !== '');
  const cells = (lines[0] ?? '').split(',').map(splitUnit);
  const header = cells.map(([name]) => name);
  const units = cells.map(([, unit]) => unit);
  const columns: number[][] = header.map(() => []);
  for (let i = 1; i < lines.length; i++) {
    const cells = (lines[i] as string).split(',');
    header.forEach((_, j) => (columns[j] as number[]).push(Number(cells[j])));
  }
  return { header, units, columns };
}
