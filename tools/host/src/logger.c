/* The importer's fmi2CallbackLogger. It is variadic (printf-style), which Rust cannot
 * define on stable, so it is C: format with vsnprintf exactly as C does for any format and
 * arguments, then hand the text to the Rust sink (importer.rs, robot_arm_host_log_sink). */

/* mingw-w64 (Windows): the C99-conforming printf family of its static libmingwex rather than
 * msvcrt's (which writes "%g" of 1e-5 as "1e-005" and lacks "%zu"), so messages read the same
 * on every platform; it adds no DLL import. */
#if defined(__MINGW32__) && !defined(__USE_MINGW_ANSI_STDIO)
#define __USE_MINGW_ANSI_STDIO 1
#endif

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

void robot_arm_host_log_sink(void *environment, const char *instance_name, int status,
                             const char *category, const char *message);

void robot_arm_host_logger(void *environment, const char *instance_name, int status,
                           const char *category, const char *message, ...) {
    char buf[512];
    va_list ap, again;
    int n;

    if (message == NULL) {
        robot_arm_host_log_sink(environment, instance_name, status, category, "");
        return;
    }
    va_start(ap, message);
    va_copy(again, ap);
    n = vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    if (n < 0) {
        /* a format vsnprintf rejects: record it unformatted */
        robot_arm_host_log_sink(environment, instance_name, status, category, message);
    } else if ((size_t)n < sizeof buf) {
        robot_arm_host_log_sink(environment, instance_name, status, category, buf);
    } else {
        char *big = malloc((size_t)n + 1);
        if (big != NULL) {
            vsnprintf(big, (size_t)n + 1, message, again);
            robot_arm_host_log_sink(environment, instance_name, status, category, big);
            free(big);
        } else {
            robot_arm_host_log_sink(environment, instance_name, status, category, message);
        }
    }
    va_end(again);
}
