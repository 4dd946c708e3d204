"""The plant FMUs under -fsanitize=undefined,address: every robot's (tests/fmu_profiles.py) and the Probe are built with those flags into a
temporary folder (harness.fmus.build_project; AddFmu.cmake's FMU_EXTRA_C_FLAGS, here from the environment), and a
small C driver compiled with the same sanitizers loads each library with dlopen and calls the FMI 2.0 and 3.0
functions through the misuse and boundary cases (substep 1e-300 and 1e-12, huge and non-finite steps, NaN/inf
parameters and inputs, a bad pulse shape, a blown-up state, FMU state get/set/serialize and bad blobs, null
arguments). Any sanitizer report fails the test (halt_on_error); it is skipped only when the compiler cannot build
and run a sanitized program."""
from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from fmu_profiles import PROFILES, ROBOT_MODELS
from harness import fmus

ROOT = Path(__file__).resolve().parent.parent
SANITIZE = ["-fsanitize=undefined,address,float-cast-overflow", "-fno-sanitize-recover=all",
            "-fno-omit-frame-pointer", "-g"]  # float-cast-overflow: GCC's -fsanitize=undefined leaves it out
RUN_ENV = {"ASAN_OPTIONS": "halt_on_error=1:abort_on_error=0:detect_leaks=1:exitcode=86",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1:exitcode=87"}
REPORTS = ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error:", "SUMMARY: ")
OK, ERROR = "0", "3"

DRIVER = r"""
/* Reads one command a line from stdin and prints one answer line "= <status>..." per command; every message the
 * FMU logs is printed before it as "log <status> <message>". */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

static void *library;
static int version;
static const char *token;
static void *instance;
static void *saved;
static unsigned char *blob;
static size_t blob_size;

static void *symbol(const char *name) {
    void *f = dlsym(library, name);
    if (!f) {
        fprintf(stderr, "driver: %s is not exported\n", name);
        exit(2);
    }
    return f;
}
#define CALL(name) ((name##TYPE *)symbol(#name))

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                 fmi2String message, ...) {
    (void)env, (void)name, (void)category;
    printf("log %d %s\n", (int)status, message);
}
static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env, (void)category;
    printf("log %d %s\n", (int)status, message);
}
static const fmi2CallbackFunctions callbacks2 = {logger2, calloc, free, NULL, NULL};

static void *instantiate(const char *with_token, int model_exchange) {
    if (version == 3) {
        if (model_exchange)
            return CALL(fmi3InstantiateModelExchange)("driver", with_token, NULL, 0, 1, NULL, logger3);
        return CALL(fmi3InstantiateCoSimulation)("driver", with_token, NULL, 0, 1, 0, 0, NULL, 0, NULL, logger3, NULL);
    }
    return CALL(fmi2Instantiate)("driver", model_exchange ? fmi2ModelExchange : fmi2CoSimulation, with_token, NULL,
                                 &callbacks2, 0, 1);
}

static void free_instance(void) {
    if (!instance) return;
    if (version == 3) CALL(fmi3FreeInstance)(instance);
    else CALL(fmi2FreeInstance)(instance);
    instance = NULL;
}

static int set(void *c, const unsigned *vr, size_t n, const double *value) {
    if (version == 3) return CALL(fmi3SetFloat64)(c, vr, n, value, n);
    return CALL(fmi2SetReal)(c, vr, n, value);
}
static int get(void *c, const unsigned *vr, size_t n, double *value) {
    if (version == 3) return CALL(fmi3GetFloat64)(c, vr, n, value, n);
    return CALL(fmi2GetReal)(c, vr, n, value);
}
static int do_step(void *c, double t, double h) {
    if (version == 3) {
        fmi3Boolean event, terminate, early;
        fmi3Float64 last;
        return CALL(fmi3DoStep)(c, t, h, 1, &event, &terminate, &early, &last);
    }
    return CALL(fmi2DoStep)(c, t, h, 1);
}
static int init(void) {
    int status;
    if (version == 3) {
        status = (int)CALL(fmi3EnterInitializationMode)(instance, 0, 0.0, 0.0, 0, 0.0);
        return status ? status : (int)CALL(fmi3ExitInitializationMode)(instance);
    }
    status = (int)CALL(fmi2SetupExperiment)(instance, 0, 0.0, 0.0, 0, 0.0);
    if (!status) status = (int)CALL(fmi2EnterInitializationMode)(instance);
    return status ? status : (int)CALL(fmi2ExitInitializationMode)(instance);
}
static int get_state(void *c, void **state) {
    return version == 3 ? CALL(fmi3GetFMUState)(c, state) : CALL(fmi2GetFMUstate)(c, state);
}
static int set_state(void *c, void *state) {
    return version == 3 ? CALL(fmi3SetFMUState)(c, state) : CALL(fmi2SetFMUstate)(c, state);
}
static int free_state(void **state) {
    return version == 3 ? CALL(fmi3FreeFMUState)(instance, state) : CALL(fmi2FreeFMUstate)(instance, state);
}
static int state_size(void *state, size_t *size) {
    return version == 3 ? CALL(fmi3SerializedFMUStateSize)(instance, state, size)
                        : CALL(fmi2SerializedFMUstateSize)(instance, state, size);
}
static int serialize(void *state, unsigned char *bytes, size_t size) {
    return version == 3 ? CALL(fmi3SerializeFMUState)(instance, state, bytes, size)
                        : CALL(fmi2SerializeFMUstate)(instance, state, (fmi2Byte *)bytes, size);
}
static int deserialize(const unsigned char *bytes, size_t size, void **state) {
    return version == 3 ? CALL(fmi3DeserializeFMUState)(instance, bytes, size, state)
                        : CALL(fmi2DeSerializeFMUstate)(instance, (const fmi2Byte *)bytes, size, state);
}

static void command(char *line) {
    char name[32] = "";
    char a[64] = "", b[64] = "";
    int fields = sscanf(line, "%31s %63s %63s", name, a, b);
    if (fields < 1) return;
    double x = strtod(a, NULL), y = strtod(b, NULL);
    unsigned vr = (unsigned)strtoul(a, NULL, 10);
    if (!strcmp(name, "new")) {
        free_instance();
        instance = instantiate(fields > 1 ? a : token, 0);
        printf("= %d\n", instance != NULL);
    } else if (!strcmp(name, "model_exchange")) {
        void *other = instantiate(token, 1);
        printf("= %d\n", other != NULL);
    } else if (!strcmp(name, "set")) {
        printf("= %d\n", set(instance, &vr, 1, &y));
    } else if (!strcmp(name, "get")) {
        double value = 0.0;
        int status = get(instance, &vr, 1, &value);
        printf("= %d %.17g\n", status, value);
    } else if (!strcmp(name, "init")) {
        printf("= %d\n", init());
    } else if (!strcmp(name, "step")) {
        printf("= %d\n", do_step(instance, x, y));
    } else if (!strcmp(name, "steps")) {  /* steps <n> <h> from the FMU's time: the first non-OK status */
        int status = 0;
        double t = 0.0;
        unsigned time_vr = 0;
        get(instance, &time_vr, 1, &t);
        for (long i = 0; i < (long)x && !status; i++) status = do_step(instance, t + i * y, y);
        printf("= %d\n", status);
    } else if (!strcmp(name, "terminate")) {
        printf("= %d\n", version == 3 ? CALL(fmi3Terminate)(instance) : CALL(fmi2Terminate)(instance));
    } else if (!strcmp(name, "reset")) {
        printf("= %d\n", version == 3 ? CALL(fmi3Reset)(instance) : CALL(fmi2Reset)(instance));
    } else if (!strcmp(name, "save")) {  /* get the state (reusing the saved one) and serialize it */
        int s1 = get_state(instance, &saved);
        free(blob);
        blob_size = 0;
        int s2 = state_size(saved, &blob_size);
        blob = malloc(blob_size);
        int s3 = serialize(saved, blob, blob_size);
        printf("= %d %d %d\n", s1, s2, s3);
    } else if (!strcmp(name, "restore")) {  /* deserialize the blob, set it, free it */
        void *restored = NULL;
        int s1 = deserialize(blob, blob_size, &restored);
        int s2 = set_state(instance, restored);
        int s3 = free_state(&restored);
        printf("= %d %d %d\n", s1, s2, s3);
    } else if (!strcmp(name, "bad_states")) {  /* every answer should be an error */
        void *restored = NULL;
        unsigned char *corrupt = malloc(blob_size);
        memcpy(corrupt, blob, blob_size);
        corrupt[0] ^= 0xff;
        unsigned char small[4];
        int s1 = deserialize(blob, blob_size - 1, &restored);
        int s2 = deserialize(corrupt, blob_size, &restored);
        int s3 = serialize(saved, small, sizeof small);
        int s4 = set_state(instance, NULL);
        int s5 = serialize(corrupt, small, sizeof small);
        int s6 = set_state(instance, corrupt);
        free(corrupt);
        printf("= %d %d %d %d %d %d\n", s1, s2, s3, s4, s5, s6);
    } else if (!strcmp(name, "free_state")) {
        int status = free_state(&saved);
        free(blob);
        blob = NULL;
        printf("= %d\n", status);
    } else if (!strcmp(name, "nulls")) {  /* null arrays and a null instance: every answer should be an error */
        unsigned one = 1;
        double value = 0.0;
        int s1 = set(instance, &one, 1, NULL);
        int s2 = get(instance, NULL, 1, &value);
        int s3 = do_step(NULL, 0.0, 1e-3);
        int s4 = get(NULL, &one, 1, &value);
        int s5 = set_state(NULL, saved);
        int s6 = version == 3 ? CALL(fmi3DoStep)(instance, 0.0, 1e-3, 1, NULL, NULL, NULL, NULL)
                              : CALL(fmi2GetRealStatus)(instance, fmi2LastSuccessfulTime, NULL);
        if (version == 3) CALL(fmi3FreeInstance)(NULL);
        else CALL(fmi2FreeInstance)(NULL);
        printf("= %d %d %d %d %d %d\n", s1, s2, s3, s4, s5, s6);
    } else if (!strcmp(name, "other_types")) {  /* an Int32/Integer getter: none for one reference, fine for none */
        int value[1];
        unsigned one = 1;
        int s1 = version == 3 ? CALL(fmi3GetInt32)(instance, &one, 1, value, 1) : CALL(fmi2GetInteger)(instance, &one, 1, value);
        int s2 = version == 3 ? CALL(fmi3GetInt32)(instance, NULL, 0, NULL, 0) : CALL(fmi2GetInteger)(instance, NULL, 0, NULL);
        printf("= %d %d\n", s1, s2);
    } else {
        fprintf(stderr, "driver: unknown command %s\n", name);
        exit(2);
    }
}

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: driver <library> <FMI version> <token>\n");
        return 2;
    }
    setvbuf(stdout, NULL, _IOLBF, 0);
    library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "driver: %s\n", dlerror());
        return 2;
    }
    version = atoi(argv[2]);
    token = argv[3];
    char line[256];
    while (fgets(line, sizeof line, stdin)) command(line);
    if (saved) free_state(&saved);
    free_instance();
    free(blob);
    return 0;
}
"""


def _compiler() -> str:
    return os.environ.get("CC") or "cc"


def _run(command, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(command, capture_output=True, text=True, timeout=120, **kwargs)


@pytest.fixture(scope="module")
def sanitized(tmp_path_factory):
    """The sanitized robot and Probe libraries (by model and FMI version, with their tokens and value references)
    and the sanitized driver; skipped if the compiler cannot build and run a sanitized program."""
    root = tmp_path_factory.mktemp("sanitized")
    compiler = _compiler()
    if shutil.which(compiler) is None:
        pytest.skip(f"no C compiler {compiler!r} on PATH")
    check_source, check = root / "sanitizer_check.c", root / "sanitizer_check"
    check_source.write_text("#include <stdlib.h>\nint main(void) { free(malloc(8)); return 0; }\n")
    compiled = _run([compiler, *SANITIZE, str(check_source), "-o", str(check)])
    if compiled.returncode != 0 or _run([str(check)], env={**os.environ, **RUN_ENV}).returncode != 0:
        pytest.skip(f"{compiler} lacks the address/undefined sanitizer runtime: {compiled.stderr.strip()[-300:]}")

    (root / "driver.c").write_text(DRIVER)
    compile_ = _run([compiler, "-std=gnu11", "-Wall", "-Wextra", "-Werror", *SANITIZE, f"-I{fmus.fmi_headers_dir()}",
                     str(root / "driver.c"), "-ldl", "-o", str(root / "driver")])
    assert compile_.returncode == 0, compile_.stderr

    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("FMU_EXTRA_C_FLAGS", " ".join(SANITIZE))  # AddFmu.cmake's FMU_EXTRA_C_FLAGS default
        for key, value in RUN_ENV.items():  # the description tool runs sanitized during the build
            patch.setenv(key, value)
        built = fmus.build_project(ROOT / "fmus", root / "robots" / "fmus", root / "robots" / "cmake")
        built += fmus.build_project(ROOT / "tests" / "robots" / "probe" / "fmu", root / "probe" / "fmus",
                                    root / "probe" / "cmake")

    libraries = {}
    for path in built:
        md = read_model_description(str(path))
        version = int(md.fmiVersion[0])
        unpacked = root / "unpacked" / f"{md.modelName}{version}"
        with zipfile.ZipFile(path) as archive:
            archive.extractall(unpacked)
        (library,) = (unpacked / "binaries").glob(f"*/{md.coSimulation.modelIdentifier}.so")
        vrs = {v.name: v.valueReference for v in md.modelVariables}
        libraries[md.modelName, version] = (library, md.guid, vrs)
    return root / "driver", libraries


class Script:
    """Driver commands with the status each must answer and a text its logged messages must hold."""

    def __init__(self, vrs: dict[str, int]):
        self.vrs = vrs
        self.lines: list[str] = []
        self.expected: list[tuple[tuple[str, ...], str | None]] = []

    def __call__(self, line: str, *statuses: str, log: str | None = None) -> "Script":
        words = line.split()
        if words[0] in ("set", "get"):
            words[1] = str(self.vrs.get(words[1], words[1]))  # a name, or a raw (unknown) reference
        self.lines.append(" ".join(words))
        self.expected.append((statuses, log))
        return self

    def fresh(self, **values: float) -> "Script":
        self("new", "1")
        for name, value in values.items():
            self(f"set {name} {value!r}", OK)
        return self


def misuse_script(model: str, vrs: dict[str, int]) -> Script:
    s = Script(vrs)
    profile = PROFILES.get(model)
    site_z = profile.site_1_start[2] if profile else 0.0
    # values outside the declared ranges, refused when set; non-finite parameters, refused at initialisation
    s.fresh()("set substep 1e-300", ERROR, log="outside its declared range")("set substep 1e-12", ERROR)
    s("set substep nan", ERROR, log="substep = nan: outside")("init", OK)
    s.fresh(g_z=float("inf"))("init", ERROR, log="g_z = inf is not finite")
    s.fresh(substep=1e-7)("init", OK)("step 0 1e-3", OK)("step 1e-3 0.0100001", ERROR, log="more than the 100000")
    # huge and non-finite steps (the time stays where it was)
    s.fresh()("init", OK)("step 0 1e300", ERROR, log="substeps")("step 0 1e3", ERROR, log="substeps")
    s("step 0 inf", ERROR)("step nan 1e-3", ERROR)("step 0 10", OK)("step 10 1e-300", OK)("get time", OK)
    # non-finite inputs refuse the step and leave the instance usable; a bad pulse shape likewise
    s.fresh(pulse_1_onset=float("inf"), pulse_1_duration=0.01)("init", OK)
    s("step 0 1e-3", ERROR, log="input pulse_1_onset = inf is not finite")("set pulse_1_onset 0.0", OK)
    s("set pulse_1_peak inf", ERROR, log="pulse_1_peak = inf: outside")("set pulse_1_peak 1e308", ERROR)
    s("step 0 1e-3", OK)("set obstacle_1_d nan", OK)("step 1e-3 1e-3", ERROR, log="obstacle_1_d")
    s("set obstacle_1_d 0", OK)("set pulse_1_shape 0.5", OK)("step 1e-3 1e-3", ERROR, log="pulse_1_shape = 0.5")
    s("set pulse_1_duration 0", OK)("step 1e-3 1e-3", OK)
    # a finite start rate too large for the state: the run ends in the error state
    s.fresh(**(profile.blow_up if profile else {"vel_x_start": 1.7e308}))("init", OK)
    s("step 0 1e-3", ERROR, log="non-finite")
    s("step 1e-3 1e-3", ERROR)("save", ERROR)
    # the physics through contacts, friction, both pulse shapes and a sphere around the site (normal at the centre)
    s.fresh(friction_mu=0.4, contact_exponent=1.5, obstacle_1_nx=1.0, obstacle_1_d=0.001, obstacle_1_vy=0.1,
            sphere_1_cz=site_z, sphere_1_radius=0.002, pulse_1_onset=0.0105, pulse_1_duration=0.02,
            pulse_1_peak=0.5, pulse_1_dir_z=1.0)
    s("init", OK)("steps 40 1e-3", OK)("set pulse_1_shape 1", OK)("set pulse_1_onset 0.05", OK)("steps 40 1e-3", OK)
    # FMU state: get, serialize, deserialize, set, and blobs that are not this FMU's
    s.fresh()("init", OK)("steps 10 1e-3", OK)("save", OK, OK, OK)("steps 5 1e-3", OK)("save", OK, OK, OK)
    s("restore", OK, OK, OK)("steps 5 1e-3", OK)("bad_states", *[ERROR] * 6)("free_state", OK)
    # calls out of order, unknown references, null arguments, other types, other interfaces
    s.fresh()("step 0 1e-3", ERROR, log="not allowed")("get 100000", ERROR)("init", OK)
    s("set 100000 1", ERROR)("nulls", *[ERROR] * 6)("other_types", ERROR, OK)
    s("terminate", OK)("step 0 1e-3", ERROR)("reset", OK)("init", OK)("step 0 1e-3", OK)
    s("model_exchange", "0")("new {00000000-0000-0000-0000-000000000000}", "0")
    return s


@pytest.mark.parametrize("model, version", [(m, v) for m in (*ROBOT_MODELS, "Probe") for v in (3, 2)])
def test_fmi_calls_under_address_and_undefined_behaviour_sanitizers(sanitized, model, version):
    driver, libraries = sanitized
    library, token, vrs = libraries[model, version]
    script = misuse_script(model, vrs)
    run = _run([str(driver), str(library), str(version), token], input="\n".join(script.lines) + "\n",
               env={**os.environ, **RUN_ENV})
    reports = [line for line in run.stderr.splitlines() if any(r in line for r in REPORTS)]
    assert run.returncode == 0 and not reports, f"exit {run.returncode}, sanitizer output:\n{run.stderr[-4000:]}"

    answers: list[tuple[list[str], list[str]]] = []
    logs: list[str] = []
    for line in run.stdout.splitlines():
        if line.startswith("log "):
            logs.append(line)
        elif line.startswith("= "):
            answers.append((line.split()[1:], logs))
            logs = []
    assert len(answers) == len(script.lines), run.stdout[-2000:]
    for line, (statuses, log), (answer, messages) in zip(script.lines, script.expected, answers):
        assert tuple(answer[:len(statuses)]) == statuses, (line, answer, messages)
        if log is not None:
            assert any(log in m for m in messages), (line, log, messages)
