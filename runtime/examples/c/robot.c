/*
 * A robot's control loop with libevoctf: load an exported champion, then
 * for every sensor frame take one control step and print the wheel outputs.
 *
 *   robot GENOME FRAMES
 *
 * GENOME is an evoctf-genome/1 document (GET /api/runs/{id}/champion) or,
 * if its name ends in ".bin", the compact form (GET .../champion.bin).
 * FRAMES holds one frame a line: the controller's inputs (150 for the
 * paper's robots: 30 sectors x 5 classes, each in [0, 1]) separated by
 * spaces. On a robot the frames come from the sensor; here they come from a
 * file, e.g. the readings recorded in a replay.
 *
 * Output: one line a frame, the outputs printed with 17 significant digits
 * (enough to read back the exact double). Errors go to stderr with
 * libevoctf's message, and the exit status is 1.
 *
 * Build (from the repository root, after cargo build -p evoctf-runtime):
 *   cc -std=c99 -Wall -Iruntime/include runtime/examples/c/robot.c \
 *      -Ltarget/debug -levoctf -Wl,-rpath,target/debug -o robot
 */
#include <evoctf.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static unsigned char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) {
        perror(path);
        return NULL;
    }
    size_t cap = 1 << 16, n = 0;
    unsigned char *buf = malloc(cap);
    size_t got;
    while (buf && (got = fread(buf + n, 1, cap - n, f)) > 0) {
        n += got;
        if (n == cap) {
            unsigned char *bigger = realloc(buf, cap *= 2);
            if (!bigger) {
                free(buf);
            }
            buf = bigger;
        }
    }
    fclose(f);
    *len = n;
    return buf;
}

static int ends_with(const char *s, const char *tail) {
    size_t a = strlen(s), b = strlen(tail);
    return a >= b && strcmp(s + a - b, tail) == 0;
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s GENOME FRAMES\n", argv[0]);
        return 2;
    }
    size_t len = 0;
    unsigned char *genome = read_file(argv[1], &len);
    if (!genome) {
        return 1;
    }
    EvoctfController *c = NULL;
    EvoctfStatus status = ends_with(argv[1], ".bin")
                              ? evoctf_controller_from_compact(genome, len, &c)
                              : evoctf_controller_from_json((const char *)genome, len, &c);
    free(genome);
    if (status != EVOCTF_STATUS_OK) {
        fprintf(stderr, "%s: %s (status %d)\n", argv[1], evoctf_last_error(), (int)status);
        return 1;
    }
    size_t n_in = evoctf_controller_inputs(c), n_out = evoctf_controller_outputs(c);
    fprintf(stderr, "libevoctf %s: %zu inputs, %zu outputs, %zu bytes\n", evoctf_version(), n_in,
            n_out, evoctf_controller_memory(c));

    FILE *frames = fopen(argv[2], "r");
    if (!frames) {
        perror(argv[2]);
        evoctf_controller_free(c);
        return 1;
    }
    float *in = malloc(n_in * sizeof *in);
    double *out = malloc(n_out * sizeof *out);
    int rc = 0;
    for (size_t t = 0; in && out; t++) {
        size_t k = 0;
        while (k < n_in && fscanf(frames, "%f", &in[k]) == 1) {
            k++;
        }
        if (k == 0 && feof(frames)) {
            break;
        }
        /* A short frame is passed on as it is: the library says what is wrong. */
        status = evoctf_controller_step_f32(c, in, k, out, n_out);
        if (status != EVOCTF_STATUS_OK) {
            fprintf(stderr, "frame %zu: %s (status %d)\n", t, evoctf_last_error(), (int)status);
            rc = 1;
            break;
        }
        for (size_t o = 0; o < n_out; o++) {
            printf(o ? " %.17g" : "%.17g", out[o]);
        }
        printf("\n");
    }
    free(in);
    free(out);
    fclose(frames);
    evoctf_controller_free(c);
    return rc;
}
